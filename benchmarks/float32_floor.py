"""Is a teacher-forced step that misses native MuJoCo's tight tolerances a model difference or float32's floor?

MJX steps in float32, native MuJoCo in float64. Where a step is ill-conditioned (a contact at the edge of its
activation distance, for example), a change of the input state below float32's resolution changes the result. This
replays the teacher-forced harness of `tests/test_mujoco_physics.py` (imported) and, for every step that misses the
tight tolerances and for as many tight contact steps as controls, steps native MuJoCo again from the same state with
qpos and qvel perturbed relatively by `eps` (Gaussian, `--draws` draws per scale): once at 2^-24 (float32's rounding
of the state MJX receives) and once at 1e-6 (roughly the relative error float32 arithmetic accumulates through a
forward pass). Printed per step: our step's distance from native (qvel, reward), native's own spread at each scale
(the largest distance of a perturbed native step from the unperturbed one; a plain rerun first, which must be 0) and
the distance from our step to the nearest perturbed native step at 2^-24, how many of those are tight to ours, and
how many of our steps from starts perturbed by one float32 ulp (2^-23, one batched call) are tight to native's
(`tests/test_mujoco_physics.py`'s `at_float32s_floor` takes either as float32's floor). A miss whose distance lies
within native's spread at 2^-24 is below what float32 can decide (more so where a perturbed native step lands near
ours), as is one that our perturbed steps resolve; one far outside native's spread at 1e-6 that neither resolves is
not explained by the state's conditioning.

    python benchmarks/float32_floor.py --task humanoid_dir --seeds 0 1 --steps 192
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def distances(outs, rec, side):
    """(qvel, reward) distances of each perturbed native step from native's step (`side` 1) or ours (0)."""
    q_ref, r_ref = rec["qvel"][side], rec["reward"][side]
    return [(float(np.max(np.abs(v - q_ref))), abs(r - r_ref)) for _, v, r, _ in outs]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="humanoid_dir")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--steps", type=int, default=192, help="teacher-forced steps per seed (a multiple of 16)")
    p.add_argument("--draws", type=int, default=16, help="perturbed native steps per scale")
    args = p.parse_args(argv)

    import test_mujoco_physics as harness

    print(f"{args.task}, seeds {args.seeds}, {args.steps} steps each; native spread over {args.draws} draws")
    print("| seed | step | contact | tight | ours - native: qvel / reward | native rerun | native spread at 2^-24 | "
          "at 1e-6 | nearest perturbed native (2^-24) - ours | perturbed native steps tight to ours | "
          "our steps from starts one float32 ulp away, tight to native |")
    print("|---|---:|---|---|---|---|---|---|---|---|---|")
    for seed in args.seeds:
        records = harness.teacher_forced(args.task, args.steps, seed)
        tight = [harness.tight(r) for r in records]
        missed = [i for i, ok in enumerate(tight) if not ok]
        controls = [i for i, ok in enumerate(tight) if ok and records[i]["contact"]][:: 16][: max(len(missed), 3)]
        for i in sorted(missed + controls):
            rec = records[i]
            ours = (float(np.max(np.abs(rec["qvel"][0] - rec["qvel"][1]))), abs(rec["reward"][0] - rec["reward"][1]))
            runs = {eps: harness.perturbed_native(rec, eps, args.draws if eps else 1, seed=i)
                    for eps in (0.0, harness.FLOAT32, 1e-6)}
            cells = [max(distances(runs[eps], rec, 1)) for eps in runs]
            cells.append(min(distances(runs[harness.FLOAT32], rec, 0)))  # the perturbed native step nearest ours
            branch = sum(harness.tight(rec, ref) for ref in runs[harness.FLOAT32])
            ours_branch = sum(harness.tight(harness.with_ours(rec, step))
                              for step in harness.perturbed_ours(rec, seed=i))
            print(f"| {seed} | {i} | {'yes' if rec['contact'] else 'no'} | {'yes' if i not in missed else 'no'} | "
                  f"{ours[0]:.2g} / {ours[1]:.2g} | " + " | ".join(f"{q:.2g} / {r:.2g}" for q, r in cells) +
                  f" | {branch} of {args.draws} | {ours_branch} of {harness.B} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
