"""Raw environment throughput of the MuJoCo task distributions (envs/mujoco/), optionally against brax.

For every task and batch size: a jitted `lax.scan` over `--steps` steps of `vmap`ped envs with
uniform random actions in [-1, 1]. Compile time (trace + XLA compile, via `.lower().compile()`) is
reported separately from steady-state throughput (timed after one warm-up call, with
`block_until_ready`, median of `--reps` calls). Modes:

Every ours-mode runs once per `--model` (default: reference,brax, side by side in one call, so the
before/after of the faithful models comes from one process on one machine):

  trial        ours through the meta-RL `Trial` wrapper (time limits, auto-reset with fresh reset
               noise every step, done flag, task resampling at trial boundaries): what training sees
  raw          ours, `env.step` only (no resets, no time limit): the wrapper's overhead is trial/raw
  brax         (--brax) `brax.envs.get_environment(robot, backend='mjx')`, `env.step` only, with
               its solver options set to those of our model="brax" (equal physics; only the
               cheetah/walker line-search cap differs from brax's default, 10 vs 50)
  brax_wrapped (--brax) the same wrapped with brax's training wrappers (EpisodeWrapper(200) +
               AutoResetWrapper, which resets to a cached first state): brax's analogue of `trial`
  brax_default (--modes) brax's env with its own default solver options

Differences in work that remain by design: ant/humanoid compute contact forces
(`rne_postconstraint`) for their reward/observation, brax's ant/humanoid do not; walker_params
simulates a different model per env; `trial` draws fresh reset noise every step (the wrapper
evaluates a reset each step and selects it where an episode ended).

    python benchmarks/bench_envs.py --modes raw          # GPU defaults: 1024 4096 16384 envs, both models
    python benchmarks/bench_envs.py --cpu-small --brax   # CPU: 16 and 128 envs, few steps
    python benchmarks/bench_envs.py --model reference --tasks ant_dir --batch 16
    python benchmarks/bench_envs.py --tasks ant_dir --batch 4096 --steps 500 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

import jax
import jax.numpy as jnp

TASKS = ["cheetah_dir", "walker_params", "ant_dir", "humanoid_dir"]
BRAX_NAME = {"cheetah_dir": "halfcheetah", "walker_params": "walker2d", "ant_dir": "ant", "humanoid_dir": "humanoid"}


def _scan_runner(step_fn, batch: int, action_dim: int, steps: int):
    """jit(state, key) -> (state, reward sum): `steps` vmapped steps under random actions."""

    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (batch, action_dim), jnp.float32, -1.0, 1.0)
            s, r = step_fn(s, a, k)
            return s, jnp.sum(r)

        state, rewards = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state, jnp.sum(rewards)

    donate = (0,) if jax.default_backend() != "cpu" else ()
    return jax.jit(run, donate_argnums=donate)


def build(mode: str, task: str, batch: int, steps: int, key, model: str = "reference", **env_kwargs):
    """(initial batched state, jitted runner, action_dim) for one mode; `env_kwargs`: the task's fields
    (e.g. `iterations`), for the "trial" and "raw" modes."""
    if mode in ("trial", "raw"):
        from hyperjax_envs import Trial, make

        if model != "reference":  # tasks without a `model` field get their default
            env_kwargs["model"] = model
        env = make(task, **env_kwargs)
        keys = jax.random.split(key, batch)
        if mode == "trial":
            trial = Trial(env)
            state, _ = jax.jit(jax.vmap(trial.reset))(keys)

            def step_fn(s, a, k):
                s, ts = jax.vmap(trial.step)(s, a)
                return s, ts.reward
        else:
            tasks = jax.vmap(env.sample_task)(keys)
            state, _ = jax.jit(jax.vmap(env.reset))(keys, tasks)

            def step_fn(s, a, k):
                s, _, r, _ = jax.vmap(env.step)(jax.random.split(k, batch), s, a)
                return s, r

        return state, _scan_runner(step_fn, batch, env.action_dim, steps)

    import brax.envs
    from hyperjax_envs.mujoco.base import quiet_mujoco_compiler

    with quiet_mujoco_compiler():
        env = brax.envs.get_environment(BRAX_NAME[task], backend="mjx")
    if mode != "brax_default":  # equal physics: our solver options
        from hyperjax_envs import make

        opt = make(task, model="brax").compiled.mx.opt
        env.unwrapped.sys = env.sys.tree_replace(
            {
                "opt.solver": opt.solver,
                "opt.iterations": opt.iterations,
                "opt.ls_iterations": opt.ls_iterations,
                "opt.disableflags": opt.disableflags,
            }
        )
    if mode in ("brax", "brax_default"):
        state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, batch))

        def step_fn(s, a, k):
            s = jax.vmap(env.step)(s, a)
            return s, s.reward
    else:
        from brax.envs.wrappers import training

        wenv = training.wrap(env, episode_length=200)
        state = jax.jit(wenv.reset)(jax.random.split(key, batch))

        def step_fn(s, a, k):
            s = wenv.step(s, a)
            return s, s.reward

    return state, _scan_runner(step_fn, batch, env.action_size, steps)


def bench(mode, task, batch, steps, reps, seed=0, model="reference", **env_kwargs):
    key = jax.random.PRNGKey(seed)
    state, runner = build(mode, task, batch, steps, key, model, **env_kwargs)
    jax.block_until_ready(state)
    t0 = time.perf_counter()
    compiled = runner.lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    state, r = compiled(state, key)  # warm-up
    jax.block_until_ready((state, r))
    times = []
    for i in range(reps):
        k = jax.random.fold_in(key, i + 1)
        t0 = time.perf_counter()
        state, r = compiled(state, k)
        jax.block_until_ready((state, r))
        times.append(time.perf_counter() - t0)
    t = statistics.median(times)
    return dict(
        mode=mode,
        model=model if mode in ("trial", "raw") else "brax-env",
        task=task,
        batch=batch,
        steps=steps,
        reps=reps,
        compile_s=round(compile_s, 2),
        run_s=round(t, 4),
        steps_per_s=round(batch * steps / t, 1),
        best_steps_per_s=round(batch * steps / min(times), 1),
        finite=bool(jnp.isfinite(r)),
    )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=TASKS, choices=TASKS)
    p.add_argument(
        "--model",
        default="reference,brax",
        help="comma-separated models of our tasks (reference = the default, faithful; brax = brax's XMLs)",
    )
    p.add_argument("--batch", nargs="+", type=int, default=None, help="batch sizes (envs)")
    p.add_argument("--steps", type=int, default=None, help="steps per timed call")
    p.add_argument("--reps", type=int, default=None, help="timed calls (median reported)")
    p.add_argument("--cpu-small", action="store_true", help="small batches and few steps (default on CPU)")
    p.add_argument(
        "--modes", nargs="+", default=["trial", "raw"], choices=["trial", "raw", "brax", "brax_wrapped", "brax_default"]
    )
    p.add_argument("--brax", action="store_true", help="also brax's env of the same robot: modes brax, brax_wrapped")
    p.add_argument("--stat", choices=["median", "best"], default="median", help="timed-call statistic for 'vs raw'")
    p.add_argument("--json", default=None, help="write all results to this file")
    args = p.parse_args(argv)
    from hyperjax_envs.mujoco.base import MODELS

    models = [m.strip() for m in args.model.split(",") if m.strip()]
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        print(
            f"bench_envs: unknown --model {','.join(bad) or args.model!r}; valid: {', '.join(MODELS)}", file=sys.stderr
        )
        return 2

    small = args.cpu_small or jax.default_backend() == "cpu"
    batches = args.batch or ([16, 128] if small else [1024, 4096, 16384])
    steps = args.steps or (20 if small else 1000)
    reps = args.reps or (2 if small else 3)
    modes = list(dict.fromkeys(args.modes + (["brax", "brax_wrapped"] if args.brax else [])))
    modes.sort(key=lambda m: m != "raw")  # raw first: the other rows are reported relative to it

    import mujoco

    dev = jax.devices()[0]
    print(
        f"jax {jax.__version__} | backend {jax.default_backend()} | device {dev.device_kind} ({dev}) | "
        f"{len(jax.devices())} device(s) | mujoco {mujoco.__version__} | python {platform.python_version()}"
    )
    print(f"steps per call {steps}, reps {reps}, batches {batches}, modes {modes}", flush=True)
    from hyperjax_envs import make

    for task in args.tasks:
        for model in models:
            e = make(task, model=model)
            p_, m_ = e.physics, e.compiled.mj
            integrator = mujoco.mjtIntegrator(m_.opt.integrator).name.removeprefix("mjINT_").lower()
            print(
                f"  {task} [{model}]: {p_.source}/{p_.xml} {integrator} timestep {m_.opt.timestep:g} "
                f"solver {p_.solver} iterations {p_.iterations} ls_iterations {p_.ls_iterations} "
                f"eulerdamp {p_.eulerdamp} frame_skip {e.frame_skip} dt {e.dt:g}"
            )
    header = (
        f"{'task':<14}{'model':<11}{'mode':<14}{'batch':>7}{'compile s':>11}{'steps/s':>12}{'best':>12}{'vs raw':>8}"
    )
    print(
        "(env steps per second = batch * steps / time: median and best of the timed calls; "
        f"'vs raw' = {args.stat} over ours without the wrapper)"
    )
    print(header)
    print("-" * len(header))
    results = []
    # (task, batch) -> [(model, mode)]: each model's own modes; brax's envs once (they have no model)
    runs = [(m, mode) for m in models for mode in modes if mode in ("trial", "raw")]
    runs += [("brax-env", mode) for mode in modes if mode not in ("trial", "raw")]
    for task in args.tasks:
        for batch in batches:
            raw_sps = {}
            for model, mode in runs:
                try:
                    res = bench(mode, task, batch, steps, reps, model=model if model in MODELS else "brax")
                except Exception as e:  # keep going (e.g. brax not importable on this machine)
                    print(f"{task:<14}{model:<11}{mode:<14}{batch:>7}   failed: {type(e).__name__}: {e}", flush=True)
                    continue
                results.append(res)
                stat = res["steps_per_s" if args.stat == "median" else "best_steps_per_s"]
                if mode == "raw":
                    raw_sps[model] = stat
                # relative to ours-raw of the same model; brax's envs relative to our model="brax"
                ref = raw_sps.get(model if model in MODELS else "brax")
                ratio = "" if mode == "raw" or ref is None else f"{stat / ref:.2f}"
                flag = "" if res["finite"] else "  (non-finite rewards)"
                print(
                    f"{task:<14}{model:<11}{mode:<14}{batch:>7}{res['compile_s']:>11.1f}{res['steps_per_s']:>12,.0f}"
                    f"{res['best_steps_per_s']:>12,.0f}{ratio:>8}{flag}",
                    flush=True,
                )
    if args.json:
        meta = dict(
            jax=jax.__version__, backend=jax.default_backend(), device=dev.device_kind, models=models, argv=sys.argv[1:]
        )
        with open(args.json, "w") as f:
            json.dump(dict(meta=meta, results=results), f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
