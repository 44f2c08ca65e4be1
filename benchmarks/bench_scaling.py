"""Data-parallel scaling (issue 9): training env-steps/s on k local devices against k x one device.

    python benchmarks/bench_scaling.py --exp ant_dir_bias --envs 4096               # GPUs: 1, 2, 4, ... all
    XLA_FLAGS=--xla_force_host_platform_device_count=2 JAX_PLATFORMS=cpu \\
        python benchmarks/bench_scaling.py --exp grid_bias --envs 64 --chunks 2     # a CPU check of the script

Weak scaling, as data parallelism is used: on k devices the run has k times the work of the one-device
run, laid out by `hyperjax.parallel` exactly as `hyperjax run --devices k` lays it out:

  --split envs   one seed with k x `--envs` environments, the env axis split over the devices (gradients
                 reduced across them every PPO step);
  --split seeds  k seeds of `--envs` environments each, one seed per device (nothing crosses devices).

Efficiency = env-steps/s on k devices / (k x env-steps/s on one device), over `--chunks` compiled
chunks after a warm-up chunk, with `block_until_ready`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))
from bench_train import time_chunks  # noqa: E402

from hyperjax import experiments, parallel  # noqa: E402
from hyperjax.config import apply_overrides  # noqa: E402
from hyperjax.train import make_train  # noqa: E402


def measure(name: str, devices: list, envs: int, seeds: int, chunks: int, overrides: list[str]) -> dict:
    base = experiments.get(name)
    config = apply_overrides(base, [f"num_envs={envs}", *overrides])
    trainer = make_train(config)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.key(0), seeds))
    t0 = time.perf_counter()
    state, chunk = parallel.sharded_chunk(trainer, state, devices, seeds)
    compile_s = time.perf_counter() - t0
    frames = chunks * config.chunk_updates * config.steps_per_update * seeds
    return {"sps": frames / time_chunks(lambda s: chunk(s, 0), state, chunks), "compile_s": compile_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--exp", default="ant_dir_bias")
    parser.add_argument("--envs", type=int, default=4096, help="environments per device")
    parser.add_argument("--devices", type=int, nargs="+", help="device counts (default: 1, 2, 4, ... all)")
    parser.add_argument("--split", choices=["envs", "seeds"], default="envs")
    parser.add_argument("--chunks", type=int, default=3)
    parser.add_argument("--set", nargs="*", default=[], help="config overrides")
    args = parser.parse_args()

    available = jax.devices()
    counts = args.devices or [k for k in (1, 2, 4, 8, 16) if k <= len(available)]
    if 1 not in counts:
        counts = [1, *counts]
    print(f"jax {jax.__version__}, {len(available)} x {available[0].device_kind}; {args.exp}, "
          f"{args.envs} envs per device, split over {args.split}", flush=True)
    one = None
    for k in counts:
        devices = parallel.pick_devices(k)
        envs, seeds = (k * args.envs, 1) if args.split == "envs" else (args.envs, k)
        r = measure(args.exp, devices, envs, seeds, args.chunks, args.set)
        one = one or r["sps"]
        print(f"  {k} device(s): {seeds} seed(s) x {envs} envs  {r['sps']:>12,.0f} env-steps/s  "
              f"efficiency {100 * r['sps'] / (k * one):5.1f}%  compile {r['compile_s']:5.1f} s", flush=True)


if __name__ == "__main__":
    main()
