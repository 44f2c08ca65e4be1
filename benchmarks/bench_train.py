"""Training throughput on this machine: env-steps/s of whole PPO updates, seeds vmapped.

Prints one line per case: compile seconds (first chunk) and steady-state env-steps/s summed
over seeds, measured over whole compiled chunks with `block_until_ready`.
"""

from __future__ import annotations

import argparse
import time

import jax

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.train import make_train


def measure(name: str, overrides: list[str], seeds: int, chunks: int = 3) -> dict:
    config = apply_overrides(experiments.get(name), overrides)
    trainer = make_train(config)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    t0 = time.perf_counter()
    chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0).lower(state).compile()
    compile_s = time.perf_counter() - t0
    state, m = chunk(state)
    jax.block_until_ready(m)  # warm-up chunk
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = chunk(state)
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    frames = chunks * config.chunk_updates * config.steps_per_update * seeds
    return {"compile_s": compile_s, "sps": frames / dt}


CASES = [
    # (label, experiment, overrides, seeds)
    ("grid_rl2, 5 seeds vmapped", "grid_rl2", ["updates_per_chunk=5"], 5),
    ("grid_rl2, 5 seeds vmapped, 128 envs", "grid_rl2", ["updates_per_chunk=5", "num_envs=128"], 5),
    ("grid_rl2, 5 seeds vmapped, 512 envs", "grid_rl2", ["updates_per_chunk=2", "num_envs=512"], 5),
]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", default=None, help="substring of the case label to run")
    args = parser.parse_args()
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}; training env-steps/s (all seeds)")
    for label, name, overrides, seeds in CASES:
        if args.only and args.only not in label:
            continue
        r = measure(name, overrides, seeds)
        print(f"  {label:60s} {r['sps']:>12,.0f} env-steps/s   compile {r['compile_s']:5.1f} s", flush=True)


if __name__ == "__main__":
    main()
