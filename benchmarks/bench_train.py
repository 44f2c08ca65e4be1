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


def time_chunks(chunk, state, chunks: int) -> float:
    """Seconds of `chunks` calls of the compiled `chunk` (state -> (state, metrics)) after a warm-up call."""
    state, m = chunk(state)
    jax.block_until_ready(m)
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = chunk(state)
    jax.block_until_ready(m)
    return time.perf_counter() - t0


def measure(name: str, overrides: list[str], seeds: int, chunks: int = 8) -> dict:
    config = apply_overrides(experiments.get(name), overrides)
    trainer = make_train(config)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    t0 = time.perf_counter()
    chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0).lower(state).compile()
    compile_s = time.perf_counter() - t0
    frames = chunks * config.chunk_updates * config.steps_per_update * seeds
    return {"compile_s": compile_s, "sps": frames / time_chunks(chunk, state, chunks)}


CASES = [
    # (label, experiment, overrides, seeds)
    # the faithful schedule (the reference's 16 envs x 60 steps per update, evaluation every 5 updates) and the
    # `+large_batch` preset (64 x 60: 4x fewer updates per frame), each with its evaluation cost included
    ("grid_rl2 (RL2, XS, 16 envs x 60), 5 seeds vmapped", "grid_rl2", ["updates_per_chunk=10"], 5),
    ("grid_rl2+large_batch (64 envs x 60), 5 seeds vmapped", "grid_rl2+large_batch", ["updates_per_chunk=10"], 5),
    ("grid_rl2, 1 seed", "grid_rl2", ["updates_per_chunk=10"], 1),
    ("grid_bias (VariBAD + HN XS, 16 envs x 60), 5 seeds vmapped", "grid_bias", ["updates_per_chunk=10"], 5),
    ("grid_bias+large_batch (64 envs x 60), 5 seeds vmapped", "grid_bias+large_batch", ["updates_per_chunk=10"], 5),
    # the PyTorch reference's measurement (SPEC section 6: 249 frames/s on this CPU): 16 envs x 60 steps,
    # GRU 256, XL base, latent embedding 25, 2 PPO epochs x 4 minibatches, 3 VAE updates per update
    ("reference-like: VariBAD + HN XL (Bias), 16 x 60, GRU 256, 1 seed", "grid_bias",
     ["updates_per_chunk=4", "num_envs=16", "num_steps=60", "gru_size=256", "base_size=XL",
      "latent_embedding_dim=25", "ppo_epochs=2", "num_minibatches=4", "vae_updates=3"], 1),
]


def host_overhead(overrides: list[str]) -> dict:
    """A whole `grid_rl2` run (1 seed, 4e6 frames, ~100 chunks) through the host loop: logging (CSV,
    TensorBoard, progress) and orbax checkpoints, with `overrides` for the checkpoint policy."""
    import tempfile
    from pathlib import Path

    from hyperjax.runner import run

    config = apply_overrides(experiments.get("grid_rl2"), overrides)
    with tempfile.TemporaryDirectory() as d:
        s = run("grid_rl2", config, 1, Path(d) / "run", progress=False)
    return {"chunks": config.num_chunks, "host": s["host_seconds"], "train": s["train_seconds"],
            "total": s["host_seconds"] + s["train_seconds"], "saves": s["checkpoints_saved"]}


def save_seconds(name: str, repeats: int = 5) -> float:
    """Median seconds of one orbax save of a 1-seed `name` state, waiting for its async write to finish."""
    import statistics
    import tempfile
    from pathlib import Path

    import jax.numpy as jnp

    from hyperjax.checkpoint import Checkpointer

    trainer = make_train(experiments.get(name))
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 1), jnp.full(1, 1e-3))
    times = []
    with tempfile.TemporaryDirectory() as d:
        ck = Checkpointer(Path(d) / "checkpoints")
        for step in range(1, repeats + 1):
            t0 = time.perf_counter()
            ck.save(step, state)
            ck.manager.wait_until_finished()
            times.append(time.perf_counter() - t0)
        ck.close()
    return statistics.median(times)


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
    if not args.only:
        # orbax writes asynchronously, so part of its cost shows as slower chunks: compare whole loop times too
        floor = experiments.get("grid_rl2").checkpoint_min_seconds
        for name in ("grid_rl2", "grid_bias"):
            t = save_seconds(name)
            print(f"one checkpoint of {name} (1 seed), async write included: {t:.2f} s -> at most one per "
                  f"{floor:.0f} s bounds saving at {100 * t / floor:.1f}% of training even if it stalled training",
                  flush=True)
        print("host overhead of logging and checkpoints, grid_rl2 1 seed 4e6 frames (target < 5% of training):")
        base = host_overhead(["checkpoint_every=1000000"])  # one checkpoint, at the end
        for label, overrides in (("default (every 10 chunks, >= 30 s apart)", []),
                                 ("every chunk (checkpoint_every=1, checkpoint_min_seconds=0)",
                                  ["checkpoint_every=1", "checkpoint_min_seconds=0"])):
            r = host_overhead(overrides)
            print(f"  {label}: {r['chunks']} chunks, {r['saves']} saves; logging+saving "
                  f"{100 * r['host'] / r['train']:.1f}% of training time; loop {r['total']:.1f} s vs "
                  f"{base['total']:.1f} s with one save ({100 * (r['total'] / base['total'] - 1):+.1f}%)", flush=True)


if __name__ == "__main__":
    main()
