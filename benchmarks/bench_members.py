"""Throughput of the faithful regime: many members per program (issue 37 item 2).

Under the reference's schedule a member updates every 3,200 frames (Ant-Dir: 128 envs x 25 steps), so a GPU is
filled with members: all six hypernetwork schemes x 5 seeds (30 members) in one program, and the standard
policy's 5 seeds in another. For each, in the same call: training env-steps/s summed over members (whole
compiled chunks, evaluation included, after a warm-up chunk) against the raw env-steps/s of the same total
number of envs stepping the trial wrapper with random actions (`bench_envs.py`'s "trial" mode), and the ratio.

    python3 benchmarks/bench_members.py [--task ant_dir] [--seeds 5] [--chunks 3] [--updates-per-chunk 25]
                                        [--cases hn standard]

Each chunk's wall time is printed as it ends (the first, the warm-up, includes the chunk's evaluation at update 0
and any first-run cost), so a call cut short by its time limit still says what a chunk costs.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.rundir import Members
from hyperjax.train import make_train

HN_SCHEMES = ("kaiming", "normc", "orthogonal", "hfi", "weight", "bias")


def training(name: str, members: Members, chunks: int, updates_per_chunk: int) -> dict:
    config = apply_overrides(experiments.get(name), [f"updates_per_chunk={updates_per_chunk}"])
    trainer = make_train(config, members.inits)
    state = jax.jit(jax.vmap(trainer.init))(*members.keys_and_lrs(config.seed))
    t0 = time.perf_counter()
    chunk = jax.jit(jax.vmap(trainer.run_chunk, in_axes=(0, None)), donate_argnums=0).lower(
        state, jnp.int32(0)).compile()
    compile_s = time.perf_counter() - t0
    print(f"  {name}: {members.size} members compiled in {compile_s:.0f} s", flush=True)
    frames_per_chunk = config.chunk_updates * config.steps_per_update * members.size
    seconds = 0.0
    for i in range(chunks + 1):
        t0 = time.perf_counter()
        state, m = chunk(state, i)
        jax.block_until_ready(m)
        dt = time.perf_counter() - t0
        seconds += dt if i else 0.0
        print(f"    chunk {i}{' (warm-up)' if i == 0 else ''}: {dt:.1f} s, {frames_per_chunk / dt:,.0f} env-steps/s",
              flush=True)
    frames = chunks * frames_per_chunk
    return {"sps": frames / seconds, "compile_s": compile_s, "envs": config.num_envs * members.size,
            "env": config.env}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="ant_dir")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--chunks", type=int, default=3)
    parser.add_argument("--updates-per-chunk", type=int, default=25)
    parser.add_argument("--cases", nargs="+", choices=("hn", "standard"), default=["hn", "standard"])
    args = parser.parse_args()
    from bench_envs import bench  # benchmarks/ is the script's folder

    device = jax.devices()[0]
    print(f"jax {jax.__version__} on {device.platform}: {device.device_kind}", flush=True)
    cases = {"hn": (f"{args.task}_bias", Members(args.seeds, (1e-4,), HN_SCHEMES), "6 HN schemes"),
             "standard": (f"{args.task}_standard", Members(args.seeds, (1e-3,)), "standard")}
    cases = [cases[c] for c in args.cases]
    for name, members, label in cases:
        t = training(name, members, args.chunks, args.updates_per_chunk)
        raw = bench("trial", t["env"], t["envs"], 25, reps=3)
        print(f"{label:13s} {members.size:3d} members, {t['envs']:6,d} envs: training {t['sps']:>11,.0f} env-steps/s "
              f"(compile {t['compile_s']:.0f} s); raw env {raw['steps_per_s']:>11,.0f}; ratio "
              f"{t['sps'] / raw['steps_per_s']:.1%}", flush=True)


if __name__ == "__main__":
    main()
