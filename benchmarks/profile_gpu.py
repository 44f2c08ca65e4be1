"""Where a training update's time goes (issue 7): each part compiled and timed on its own, plus a trace.

    source benchmarks/device_setup.sh && python benchmarks/profile_gpu.py --exp ant_dir_bias --batch 16384
    python benchmarks/profile_gpu.py --exp grid_bias --batch 64 --trace /tmp/trace      # CPU check

Parts, each `jax.jit`-compiled alone from the same state, median of `--reps` timed calls with
`block_until_ready` (compile excluded), in seconds per update:

  env      `num_steps` steps of the task through the `Trial` wrapper, random actions (the raw ceiling)
  policy   `num_steps` agent steps alone (normalise, encoder, actor-critic, sample) on the first input,
           perturbed each step
  rollout  the whole rollout: env + policy + VariBAD's posterior step and trial recording
  ppo      GAE + the PPO epochs at the experiment's minibatch size
  ppo_1mb  the same with one minibatch per epoch (same samples, `ppo_epochs` gradient steps): the rest of
           `ppo` is the cost of many small sequential gradient steps, not of the arithmetic
  vae      VariBAD's `vae_updates` steps on a full trial buffer
  update   the whole update as training runs it

With `--trace DIR` one whole update is recorded with `jax.profiler` (a Perfetto trace in DIR) and the
device kernels are summed by name and by kind (GEMM, fusion, copy, ...): the top ones are printed.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).parent))
from bench_envs import bench  # noqa: E402

from hyperjax import experiments  # noqa: E402
from hyperjax.agent import StepInput  # noqa: E402
from hyperjax.config import apply_overrides  # noqa: E402
from hyperjax.ppo import distributions as dist  # noqa: E402
from hyperjax.train import make_train  # noqa: E402


def timed(fn, *args, reps: int = 3):
    """(median seconds, compile seconds, output, compiled function) of `jax.jit(fn)(*args)`."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), compile_s, out, compiled


def policy_only(trainer, state):
    """`num_steps` agent steps on (a perturbed copy of) the rollout's first input, as the rollout takes them."""
    env, trial = state.env, trainer.trial
    log_std = trainer.log_std(state.params)
    x = StepInput(env.obs, env.prev_action, env.prev_reward, env.trial_start)

    def step(h, key):
        k_obs, key = jax.random.split(key)  # a fresh input every step, so nothing is hoisted out of the loop
        x_t = x._replace(obs=x.obs + 0.01 * jax.random.normal(k_obs, x.obs.shape))
        h, _, actor_out, value = trainer.policy_step(state, h, x_t)
        action = dist.sample(key, actor_out, log_std, trial.discrete)
        return h, (jnp.sum(action), jnp.sum(value))

    return jax.lax.scan(step, env.hidden, jax.random.split(state.key, trainer.config.num_steps))


def kernel_summary(trace_dir: Path, top: int) -> None:
    """Device kernel time of a Perfetto trace, summed by name and by kind."""
    files = sorted(trace_dir.rglob("perfetto_trace.json.gz"))
    if not files:
        print(f"no perfetto_trace.json.gz under {trace_dir}")
        return
    events = json.load(gzip.open(files[-1]))
    events = events["traceEvents"] if isinstance(events, dict) else events
    process = {e["pid"]: e["args"]["name"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"}
    device = {pid for pid, name in process.items() if "GPU" in name or "device" in name.lower()}
    by_name, by_kind = collections.Counter(), collections.Counter()
    count = collections.Counter()
    for e in events:
        if e.get("ph") != "X" or e.get("pid") not in device:
            continue
        name, dur = e["name"], float(e.get("dur", 0))
        low = name.lower()
        kind = ("gemm" if any(s in low for s in ("gemm", "cublas", "cutlass", "xmma", "matmul", "dot")) else
                "copy/memset" if any(s in low for s in ("memcpy", "memset", "copy")) else
                "scatter/gather" if any(s in low for s in ("scatter", "gather", "dynamic-update", "dynamic_update"))
                else "reduce" if "reduce" in low else "fusion/other")
        by_name[name] += dur
        count[name] += 1
        by_kind[kind] += dur
    total = sum(by_kind.values())
    if not total:
        print(f"no device kernels in the trace (processes: {sorted(process.values())})")
        return
    print(f"device kernel time of one update: {total / 1e6:.3f} s over {sum(count.values()):,} kernels")
    for kind, dur in by_kind.most_common():
        print(f"  {kind:16s} {dur / 1e6:8.3f} s  {100 * dur / total:5.1f}%")
    print(f"top {top} kernels by total time:")
    for name, dur in by_name.most_common(top):
        print(f"  {dur / 1e6:8.4f} s {100 * dur / total:5.1f}%  x{count[name]:<6d} {name[:110]}")
    # kernels that ran n times per update belong to a loop of n iterations (e.g. 2 x 512 PPO minibatch steps:
    # n = 1024 and its multiples), so this says how many kernels each loop iteration launches and what they cost
    groups = collections.defaultdict(lambda: [0, 0.0])
    for name, n in count.items():
        groups[n][0] += 1
        groups[n][1] += by_name[name]
    print("kernels grouped by launches per update (n: distinct kernels, total time, time per launch):")
    for n, (kinds, dur) in sorted(groups.items(), key=lambda g: -g[1][1])[:12]:
        print(f"  x{n:<7d} {kinds:5d} kernels  {dur / 1e6:8.4f} s  {100 * dur / total:5.1f}%  "
              f"{dur / (kinds * n):8.1f} us each")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--exp", default="ant_dir_bias")
    parser.add_argument("--batch", type=int, default=16384)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--parts", nargs="+", default=["env", "policy", "rollout", "ppo", "ppo_1mb", "vae", "update"])
    parser.add_argument("--set", nargs="*", default=[], help="config overrides")
    parser.add_argument("--trace", type=Path, help="record one update with jax.profiler into this folder")
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()

    dev = jax.devices()[0]
    print(f"jax {jax.__version__} on {dev.platform}: {dev.device_kind}", flush=True)
    base = experiments.get(args.exp)
    config = apply_overrides(base, [f"num_envs={args.batch}", *args.set])
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.key(0))
    if state.encoder is not None:  # a full VAE buffer, so the VAE steps run (an empty one skips them)
        vae = state.encoder.vae
        buffer = vae.buffer
        in_progress = jnp.arange(buffer.length.shape[1]) == buffer.current[:, None]  # stay empty: position 0
        full = jnp.where(in_progress, buffer.length, buffer.trials.reward.shape[2])
        state = state._replace(encoder=state.encoder._replace(vae=vae._replace(buffer=buffer._replace(length=full))))
    frames = config.num_envs * config.num_steps
    print(f"{args.exp}: {config.num_envs} envs x {config.num_steps} steps = {frames:,} frames per update, "
          f"{config.ppo_epochs} epochs x {config.minibatches} minibatches, {config.accumulation_passes} "
          f"accumulation passes", flush=True)

    rollout = update = None
    results = {}
    for part in args.parts:
        if part == "env":
            r = bench("trial", config.env, config.num_envs, config.num_steps, args.reps)
            seconds, compile_s = frames / r["steps_per_s"], r["compile_s"]
        elif part == "policy":
            seconds, compile_s, *_ = timed(lambda s: policy_only(trainer, s), state, reps=args.reps)
        elif part == "rollout":
            seconds, compile_s, (_, rollout), _ = timed(trainer.rollout, state, reps=args.reps)
        elif part in ("ppo", "ppo_1mb"):
            if rollout is None:
                _, rollout = jax.jit(trainer.rollout)(state)
            ppo_trainer = trainer if part == "ppo" else make_train(
                config.replace(ppo_minibatch_samples=0, num_minibatches=1))
            seconds, compile_s, *_ = timed(ppo_trainer.ppo_update, state, rollout, reps=args.reps)
        elif part == "vae":
            if trainer.encoder.update is None:
                continue
            if rollout is None:
                _, rollout = jax.jit(trainer.rollout)(state)
            seconds, compile_s, *_ = timed(trainer.encoder.update, state.encoder, rollout.traj.latent,
                                          jax.random.key(1), reps=args.reps)
        elif part == "update":
            seconds, compile_s, _, update = timed(lambda s: trainer.update(s), state, reps=args.reps)
        else:
            parser.error(f"unknown part {part!r}")
        results[part] = seconds
        print(f"  {part:8s} {seconds:8.4f} s/update  {frames / seconds:>12,.0f} env-steps/s  "
              f"compile {compile_s:5.1f} s", flush=True)
    if "update" in results:
        print("share of the whole update: " + ", ".join(f"{p} {100 * s / results['update']:.0f}%"
                                                        for p, s in results.items() if p != "update"))

    if args.trace:
        if update is None:  # else the "update" part's compiled (and warmed-up) update is traced
            update = jax.jit(lambda s: trainer.update(s))
            jax.block_until_ready(update(state))
        with jax.profiler.trace(str(args.trace), create_perfetto_trace=True):
            jax.block_until_ready(update(state))
        kernel_summary(args.trace, args.top)


if __name__ == "__main__":
    main()
