"""How low can the MJX solver's iteration caps go before a MuJoCo task leaves native MuJoCo (issue 34/37)?

Under `vmap` MJX's float32 Newton solver runs every env to its iteration cap, so the caps set the cost
of a physics step (BENCHMARKS.md: the reference ant steps 36x slower than brax's on an H100, RK4 solving
four times per physics step). For each task and each (iterations, line-search iterations) cap this replays
the teacher-forced check of `tests/test_mujoco_physics.py` (its harness, imported): a native float64
trajectory under raw N(0, 1) actions at the XML's own caps, and from every native state one env step of
ours at the cap under test. Printed per cap: the worst qpos / qvel / reward difference on steps with and
without contacts, how many steps meet the test's tight tolerances (qpos 2e-4, qvel 2e-3 + 2e-4 relative,
reward 2e-3 (1 + |r|)), and this machine's env-steps/s at each cap (`--batch` envs, 20 steps per call; on a
CPU the figures rank caps only, the GPU's are what a run pays).

    python benchmarks/solver_caps.py [--tasks ant_dir] [--caps 10/10 4/10 4/4 2/4 1/4] [--steps 64] [--seed 0]
    python3 benchmarks/solver_caps.py --tasks ant_dir humanoid_dir --caps 10/10 4/4 2/4 --batch 4096   # GPU
"""

from __future__ import annotations

import argparse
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


def tight(rec: dict) -> bool:
    (q, q_ref), (v, v_ref), (r, r_ref) = rec["qpos"], rec["qvel"], rec["reward"]
    return bool(np.all(np.abs(q - q_ref) <= 2e-4) and np.all(np.abs(v - v_ref) <= 2e-3 + 2e-4 * np.abs(v_ref))
                and abs(r - r_ref) <= 2e-3 * (1 + abs(r_ref)) and rec["done"][0] == rec["done"][1])


def worst(records: list[dict], key: str) -> float:
    return max((float(np.max(np.abs(np.asarray(r[key][0]) - np.asarray(r[key][1])))) for r in records), default=0.0)


def speed(name: str, cap: tuple[int, int], batch: int, steps: int = 20) -> float:
    """env-steps/s of `batch` envs stepping N(0, 1) actions, `steps` per jitted scan, after a warm-up call."""
    import jax
    from hyperjax_envs import make

    env = make(name, iterations=cap[0], ls_iterations=cap[1])
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state, _ = jax.vmap(env.reset)(keys, jax.vmap(env.sample_task)(keys))

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.normal(k, (batch, env.action_dim))
            return jax.vmap(env.step, in_axes=(None, 0, 0))(k, s, a)[0], None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = jax.block_until_ready(run(state, jax.random.PRNGKey(1)))
    t0 = time.perf_counter()
    jax.block_until_ready(run(state, jax.random.PRNGKey(2)))
    return batch * steps / (time.perf_counter() - t0)


def measure(name: str, cap: tuple[int, int], steps: int, seed: int, batch: int) -> dict:
    import test_mujoco_physics as harness

    t0 = time.perf_counter()
    records = harness.teacher_forced(name, steps, seed=seed, iterations=cap[0], ls_iterations=cap[1])
    wall = time.perf_counter() - t0
    sps = speed(name, cap, batch)
    contact = [r for r in records if r["contact"]]
    free = [r for r in records if not r["contact"]]
    return {"records": len(records), "contact": len(contact), "tight": sum(map(tight, records)),
            "tight_free": sum(map(tight, free)), "free": len(free), "sps": sps, "wall": wall,
            **{f"{k}_{part}": worst(rs, k) for k in ("qpos", "qvel", "reward")
               for part, rs in (("contact", contact), ("free", free))}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["ant_dir"],
                   choices=["cheetah_dir", "walker_params", "ant_dir", "humanoid_dir"])
    p.add_argument("--caps", nargs="+", type=parse_cap, default=[(10, 10), (4, 10), (4, 4), (2, 4), (1, 4)])
    p.add_argument("--steps", type=int, default=64, help="teacher-forced steps per task and cap (16 per call)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=16, help="envs of the speed measurement")
    args = p.parse_args(argv)
    if args.steps < 16 or args.steps % 16:
        p.error("--steps must be a positive multiple of 16")
    import jax

    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}; {args.steps} teacher-forced steps per cap, "
          f"seed {args.seed}", flush=True)
    print("| task | cap (iter / ls) | steps (contact) | tight: all / contact-free | worst qpos contact / free | "
          f"worst qvel contact / free | worst reward contact / free | env-steps/s ({args.batch} envs) | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.tasks:
        for cap in args.caps:
            m = measure(name, cap, args.steps, args.seed, args.batch)
            print(f"| {name} | {cap[0]} / {cap[1]} | {m['records']} ({m['contact']}) | {m['tight']} / "
                  f"{m['tight_free']} of {m['free']} | {m['qpos_contact']:.2g} / {m['qpos_free']:.2g} | "
                  f"{m['qvel_contact']:.2g} / {m['qvel_free']:.2g} | {m['reward_contact']:.2g} / "
                  f"{m['reward_free']:.2g} | {m['sps']:,.0f} | {m['wall']:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
