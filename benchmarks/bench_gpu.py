"""GPU benchmark (issue 7): raw env, our end-to-end training, and Brax PPO on the same env, one call.

    source benchmarks/device_setup.sh && python benchmarks/bench_gpu.py          # on the GPU machine
    python benchmarks/bench_gpu.py --tasks ant_dir --batch 4096 --no-brax        # a subset
    python benchmarks/bench_gpu.py --tasks cheetah_dir --no-train                # Brax PPO alone

A device call is at most 10 minutes: Brax PPO alone took 133 s wall for ant (H200, session 5) and 222 s
for halfcheetah (H100, session 13), so split tasks, or ours and Brax, over calls on one warm machine.

For every task and batch size it prints

  raw     env-steps/s of the task through the meta-RL `Trial` wrapper with uniform random actions
          (benchmarks/bench_envs.py, mode `trial`): the ceiling for training at that batch;
  train   env-steps/s of whole training updates of `<task>_bias` (VariBAD + XL hypernetwork with
          Bias-HyperInit: rollout, encoder, policy, PPO epochs, VAE steps) at `num_envs` = batch,
          one seed, over compiled chunks with `block_until_ready`; compile seconds of the chunk;
          peak GPU memory after 1 and after 1 + `--chunks` chunks (equal: memory does not grow
          with frames);
  brax    Brax PPO (its MLP policy, no meta-learning) on brax's env of the same robot on MJX at
          4096 envs, with brax's published hyperparameters for that robot; steady-state
          `training/sps` of its last evaluation epoch (the first epoch includes compilation).
          brax.training 0.14.2 calls `jax.device_put_replicated`, removed in jax 0.11: this script
          (only) puts a one-line equivalent back.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).parent))
from bench_envs import BRAX_NAME, bench  # noqa: E402

from hyperjax import experiments  # noqa: E402
from hyperjax import train as hyperjax_train  # noqa: E402
from hyperjax.config import apply_overrides  # noqa: E402
from hyperjax.train import make_train  # noqa: E402

ENV_ID = {"ant_dir": "ant_dir", "cheetah_dir": "cheetah_dir", "walker": "walker_params",
          "humanoid_dir": "humanoid_dir"}
# brax's own PPO settings for these robots (its published Colab), with budgets cut to a few evaluation epochs
BRAX_PPO = {
    "ant": dict(num_timesteps=6_000_000, episode_length=1000, num_envs=4096, batch_size=2048, num_minibatches=32,
                unroll_length=5, num_updates_per_batch=4, learning_rate=3e-4, entropy_cost=1e-2, discounting=0.97,
                reward_scaling=10, normalize_observations=True),
    "halfcheetah": dict(num_timesteps=3_000_000, episode_length=1000, num_envs=4096, batch_size=512,
                        num_minibatches=32, unroll_length=20, num_updates_per_batch=8, learning_rate=3e-4,
                        entropy_cost=1e-3, discounting=0.95, reward_scaling=1, normalize_observations=True),
}


def peak_gib() -> float:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use", 0) / 2**30


def raw_env(task: str, batch: int, steps: int = 200) -> float:
    return bench("trial", ENV_ID[task], batch, steps, reps=3)["steps_per_s"]


def train(task: str, batch: int, chunks: int, updates_per_chunk: int, overrides: list[str]) -> dict:
    config = apply_overrides(experiments.get(f"{task}_bias"),
                             [f"num_envs={batch}", f"updates_per_chunk={updates_per_chunk}", *overrides])
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.key(0))
    t0 = time.perf_counter()
    chunk = jax.jit(trainer.run_chunk, donate_argnums=0).lower(state).compile()
    compile_s = time.perf_counter() - t0
    state, m = chunk(state)
    jax.block_until_ready(m)
    peak_1 = peak_gib()
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = chunk(state)
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    frames = chunks * config.chunk_updates * config.steps_per_update
    return {"sps": frames / dt, "compile_s": compile_s, "peak_1": peak_1, "peak_n": peak_gib(),
            "return": float(m["trial_return_sum"] / max(float(m["trials"]), 1.0))}


def brax_ppo(robot: str) -> dict:
    if not hasattr(jax, "device_put_replicated"):  # removed in jax 0.11; brax.training 0.14.2 still calls it
        jax.device_put_replicated = lambda x, devices: jax.device_put(
            jax.tree.map(lambda a: jnp.stack([a] * len(devices)), x), devices[0])
    from brax import envs
    from brax.training.agents.ppo import train as ppo

    env = envs.get_environment(robot, backend="mjx")
    sps = []
    t0 = time.perf_counter()
    ppo.train(environment=env, num_evals=4, seed=0, **BRAX_PPO[robot],
              progress_fn=lambda step, metrics: sps.append(metrics.get("training/sps")))
    return {"sps": [s for s in sps if s is not None], "wall_s": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["ant_dir", "cheetah_dir"], choices=list(ENV_ID))
    parser.add_argument("--batch", type=int, nargs="+", default=[4096, 16384])
    parser.add_argument("--chunks", type=int, default=3)
    parser.add_argument("--updates-per-chunk", type=int, default=2)
    parser.add_argument("--set", nargs="*", default=[], help="config overrides for the training runs")
    parser.add_argument("--tree-optimizer", action="store_true",
                        help="variant: PPO's clip + Adam per parameter leaf (before session 10) instead of over "
                             "one flat vector")
    parser.add_argument("--no-brax", action="store_true")
    parser.add_argument("--no-raw", action="store_true")
    parser.add_argument("--no-train", action="store_true", help="neither raw nor training: Brax PPO only")
    args = parser.parse_args()

    if args.tree_optimizer:  # the optimiser without `optax.flatten`: a few kernels per parameter leaf
        hyperjax_train.make_optimizer = hyperjax_train.clip_adam
    dev = jax.devices()[0]
    print(f"jax {jax.__version__} on {dev.platform}: {dev.device_kind}", flush=True)
    for task in args.tasks:
        for batch in [] if args.no_train else args.batch:
            raw = None if args.no_raw else raw_env(task, batch)
            r = train(task, batch, args.chunks, args.updates_per_chunk, args.set)
            ratio = f"{100 * r['sps'] / raw:5.1f}% of raw" if raw else ""
            raw_s = f"{raw:>11,.0f}" if raw else f"{'(not run)':>11s}"
            print(f"{task:12s} {batch:6d} envs  raw {raw_s}  train {r['sps']:>11,.0f} env-steps/s "
                  f"{ratio}  compile {r['compile_s']:5.1f} s  peak mem {r['peak_1']:.2f} -> {r['peak_n']:.2f} GiB "
                  f"(1 -> {1 + args.chunks} chunks)  return {r['return']:.1f}", flush=True)
        if not args.no_brax and BRAX_NAME[ENV_ID[task]] in BRAX_PPO:
            robot = BRAX_NAME[ENV_ID[task]]
            try:
                b = brax_ppo(robot)
            except Exception as e:  # the peer is optional: report and go on
                print(f"{task:12s}   brax PPO ({robot}) failed: {type(e).__name__}: {e}", flush=True)
                continue
            steady = b["sps"][-1] if b["sps"] else float("nan")
            print(f"{task:12s}   4096 envs  brax PPO ({robot}, MLP) training {steady:>11,.0f} env-steps/s "
                  f"(per-eval sps {[round(s) for s in b['sps']]}, wall {b['wall_s']:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
