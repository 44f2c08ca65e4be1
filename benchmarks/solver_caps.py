"""How low can the MJX solver's iteration caps go before a MuJoCo task leaves native MuJoCo (issue 34/37)?

Under `vmap` MJX's float32 Newton loop runs until every env of the batch has converged or the cap is reached (its
line search always runs to its cap), so the caps bound the cost of a physics step (BENCHMARKS.md: the reference
ant steps 36x slower than brax's on an H100, RK4 solving four times per physics step). For each task and each
(iterations, line-search iterations) cap this replays the teacher-forced check of `tests/test_mujoco_physics.py`
(its harness, imported): a native float64 trajectory under raw N(0, 1) actions at the XML's own caps, and from
every native state one env step of ours at the cap under test. Printed per cap: the worst qpos / qvel / reward
difference on steps with and without contacts, how many steps meet the test's tight tolerances (qpos 2e-4, qvel
2e-3 + 2e-4 relative, reward 2e-3 (1 + |r|)), and this machine's env-steps/s at each cap (`--batch` envs through
the trial wrapper, uniform random actions, 20 steps per call; on a CPU the figures rank caps only, the GPU's are
what a run pays; `--no-speed` skips it), and how far our step at each cap is from our step at the first cap listed
(0 where the Newton loop converged within the lower cap on every step).

    python benchmarks/solver_caps.py [--tasks ant_dir] [--caps 10/10 4/10 4/4 2/4 1/4] [--steps 64] [--seeds 0]
    python benchmarks/solver_caps.py --caps 10/10 6/6 4/4 --steps 192 --seeds 0 1 2 3 --no-speed   # session 31
    python3 benchmarks/solver_caps.py --tasks ant_dir humanoid_dir --caps 10/10 4/4 2/4 --batch 4096   # GPU
    python3 benchmarks/solver_caps.py --speed-only --tasks ant_dir --caps 10/10 4/4 --batch 4096   # speed alone
    python benchmarks/solver_caps.py --mjx-frames ...   # with MJX 3.17's own plane-capsule contact frames
    python benchmarks/solver_caps.py --mjx-rk4 ...      # RK4 models stepped by MJX 3.17's own rungekutta4

`--speed-only` skips the native comparison (its agreement does not depend on the machine's speed) and prints
each cap's compile time and env-steps/s.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def parse_cap(text: str) -> tuple[int, int]:
    it, sep, ls = text.partition("/")
    if not sep or not it.isdigit() or not ls.isdigit() or int(it) < 1 or int(ls) < 1:
        raise argparse.ArgumentTypeError(f"a cap is ITERATIONS/LS_ITERATIONS, e.g. 4/10; got {text!r}")
    return int(it), int(ls)


def worst(records: list[dict], key: str) -> float:
    return max((float(np.max(np.abs(np.asarray(r[key][0]) - np.asarray(r[key][1])))) for r in records), default=0.0)


def speed(name: str, cap: tuple[int, int], batch: int, steps: int = 20) -> tuple[float, float]:
    """(env-steps/s, compile s) of `batch` envs through the trial wrapper (episodes reset as in training) under
    uniform random actions, `steps` per jitted call, median of 3 after a warm-up: `bench_envs.py`'s "trial"
    mode at the cap."""
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_envs import bench

    out = bench("trial", name, batch, steps, reps=3, iterations=cap[0], ls_iterations=cap[1])
    return out["steps_per_s"], out["compile_s"]


def measure(name: str, cap: tuple[int, int], steps: int, seeds: list[int], batch: int | None) -> dict:
    import test_mujoco_physics as harness

    t0 = time.perf_counter()
    records = [r for seed in seeds
               for r in harness.teacher_forced(name, steps, seed=seed, iterations=cap[0], ls_iterations=cap[1])]
    wall = time.perf_counter() - t0
    sps = speed(name, cap, batch)[0] if batch else float("nan")
    contact = [r for r in records if r["contact"]]
    free = [r for r in records if not r["contact"]]
    return {"records": records, "contact": len(contact), "tight": sum(map(harness.tight, records)),
            "tight_free": sum(map(harness.tight, free)), "free": len(free), "sps": sps, "wall": wall,
            **{f"{k}_{part}": worst(rs, k) for k in ("qpos", "qvel", "reward")
               for part, rs in (("contact", contact), ("free", free))}}


def distance(records: list[dict], base: list[dict], key: str) -> float:
    """Largest difference between our outputs in two runs of the same native steps."""
    return max(float(np.max(np.abs(np.asarray(r[key][0]) - np.asarray(b[key][0])))) for r, b in zip(records, base,
                                                                                                     strict=True))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["ant_dir"],
                   choices=["cheetah_dir", "walker_params", "ant_dir", "humanoid_dir"])
    p.add_argument("--caps", nargs="+", type=parse_cap, default=[(10, 10), (4, 10), (4, 4), (2, 4), (1, 4)])
    p.add_argument("--steps", type=int, default=64, help="teacher-forced steps per task and cap (16 per call)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="one native trajectory of --steps per seed")
    p.add_argument("--batch", type=int, default=16, help="envs of the speed measurement")
    p.add_argument("--no-speed", action="store_true", help="agreement only")
    p.add_argument("--speed-only", action="store_true", help="env-steps/s per cap, no native comparison")
    p.add_argument("--mjx-frames", action="store_true",
                   help="trace with MJX's own plane-capsule contact frames instead of MuJoCo's (the tasks' default)")
    p.add_argument("--mjx-rk4", action="store_true",
                   help="step RK4 models with MJX's own rungekutta4 (mjx.step) instead of the tasks' `_rk4_step`, "
                        "which integrates joint quaternions as MuJoCo does")
    args = p.parse_args(argv)
    if args.steps < 16 or args.steps % 16:
        p.error("--steps must be a positive multiple of 16")
    import jax

    if args.mjx_frames:
        from hyperjax_envs.mujoco import base

        base.mujoco_contact_frames = contextlib.nullcontext  # `simulate` looks it up when it is traced
    if args.mjx_rk4:
        from hyperjax_envs.mujoco import base

        base._rk4_step = base.mjx.step  # likewise
    if args.speed_only:
        rk4 = "MJX's rungekutta4" if args.mjx_rk4 else "MuJoCo's quaternion RK4"
        print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}; {args.batch} envs, 20 steps per call; {rk4}")
        print("| task | cap (iter / ls) | compile s | env-steps/s |\n|---|---|---:|---:|")
        for name in args.tasks:
            for cap in args.caps:
                sps, compile_s = speed(name, cap, args.batch)
                print(f"| {name} | {cap[0]} / {cap[1]} | {compile_s:.0f} | {sps:,.0f} |", flush=True)
        return 0
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}; {args.steps} teacher-forced steps per cap and "
          f"seed, seeds {' '.join(map(str, args.seeds))}", flush=True)
    print("| task | cap (iter / ls) | steps (contact) | tight: all / contact-free | worst qpos contact / free | "
          "worst qvel contact / free | worst reward contact / free | from the first cap: qpos / qvel / reward | "
          f"env-steps/s ({args.batch} envs) | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in args.tasks:
        base = None
        for cap in args.caps:
            m = measure(name, cap, args.steps, args.seeds, None if args.no_speed else args.batch)
            base = base or m["records"]
            gap = " / ".join(f"{distance(m['records'], base, k):.2g}" for k in ("qpos", "qvel", "reward"))
            print(f"| {name} | {cap[0]} / {cap[1]} | {len(m['records'])} ({m['contact']}) | {m['tight']} / "
                  f"{m['tight_free']} of {m['free']} | {m['qpos_contact']:.2g} / {m['qpos_free']:.2g} | "
                  f"{m['qvel_contact']:.2g} / {m['qvel_free']:.2g} | {m['reward_contact']:.2g} / "
                  f"{m['reward_free']:.2g} | {gap} | {m['sps']:,.0f} | {m['wall']:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
