"""Raw env-steps/s of ML1 Pick-Place: MJX (batched, random actions) and native Meta-World (one core).

    python benchmarks/bench_metaworld.py                        # MJX at 1024 / 4096 / 16384 envs
    python benchmarks/bench_metaworld.py --envs 16 64 --steps 20
    python benchmarks/bench_metaworld.py --native               # native Meta-World, per core
    python benchmarks/bench_metaworld.py --host --envs 64 256 --workers 0 2 16   # native, from the compiled loop
    python benchmarks/bench_metaworld.py --host --host-env ml10_native --envs 200
    python benchmarks/bench_metaworld.py --set iterations=4 ls_iterations=10
    python benchmarks/bench_metaworld.py --scripted [--native]  # scripted policy's success, 50+50 tasks
    python benchmarks/bench_metaworld.py --scripted --horizon 150 --tasks 20   # a shorter check (CPU)

MJX: `envs` environments on distinct train tasks, `steps` env steps (5 physics steps each) of
uniform random actions in one jitted `lax.scan`, timed after a compiled warm-up call; compile time
is the first call's. Native: one `metaworld` env in this process (the shim of
`hyperjax_envs.metaworld.native`), uniform random actions, resets every 500 steps, with the
shim's array-based `touching_object` and with metaworld's own per-contact loop.
Host: `ml1_pick_place_native` or `ml10_native` (`--host-env`, `envs/metaworld/host.py`), native Meta-World
restored and stepped on the host from a jitted `lax.scan` through the trial wrapper as training steps it,
`envs` trials on train tasks drawn at random (ML10: in equal blocks per class), uniform random actions, in
this process (`--workers 0`) or split among that many spawned processes; timed after a warm-up call that
also starts the workers.
Scripted: Meta-World's scripted pick-place policy (given the goal) for one 500-step episode on
each of the 50 train and 50 test variations of ML1 (seed 0); success as the reference counts it
(`info["success"]` in any step of the episode) and at the episode's last step, and the first step
of success per task. `--horizon H` ends every episode after H steps (success in any of them, and at
step H) and `--tasks N` takes the first N variations of each split, on both sides alike, so that MJX
on a CPU can be compared with native at the same cut.
Prints one table (markdown).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects key=value, got {item!r}")
        low = value.lower()
        out[key] = low == "true" if low in ("true", "false") else int(value) if value.lstrip("-").isdigit() else value
    return out


def bench_mjx(n_envs: int, steps: int, overrides: dict) -> tuple[float, float]:
    import jax
    import jax.numpy as jnp
    from hyperjax_envs.metaworld.pick_place import ML1PickPlace

    env = ML1PickPlace(**overrides)
    tasks = jax.vmap(env.task)(jnp.arange(n_envs) % 50)
    state, _ = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), n_envs), tasks)

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (n_envs, 4), minval=-1.0, maxval=1.0)
            s, obs, r, _ = jax.vmap(env.step)(jax.random.split(k, n_envs), s, a)
            return s, r.sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    t = time.perf_counter()
    state, r = run(state, jax.random.key(1))
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    state, r = run(state, jax.random.key(2))
    jax.block_until_ready(r)
    return n_envs * steps / (time.perf_counter() - t), compile_s


def bench_host(env_name: str, n_envs: int, steps: int, workers: int) -> float:
    import jax
    from hyperjax_envs import make, trial_of

    trial = trial_of(make(env_name, workers=workers))
    state, _ = trial.reset_batch(jax.random.split(jax.random.key(0), n_envs))

    @jax.jit
    def run(state, key):
        def body(s, k):
            s, ts = trial.step_batch(s, jax.random.uniform(k, (n_envs, 4), minval=-1.0, maxval=1.0))
            return s, ts.reward.sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    state, r = jax.block_until_ready(run(state, jax.random.key(1)))
    t = time.perf_counter()
    jax.block_until_ready(run(state, jax.random.key(2)))
    return n_envs * steps / (time.perf_counter() - t)


def bench_native(steps: int, array_contacts: bool) -> float:
    from hyperjax_envs.metaworld import native

    env, tasks = native.make_ml1("train", seed=0)
    if not array_contacts:
        from metaworld.sawyer_xyz_env import SawyerXYZEnv

        env.touching_object = native.original_touching_object.__get__(env, SawyerXYZEnv)
    rng = np.random.default_rng(0)
    env.set_task(tasks[0])
    env.reset()
    t = time.perf_counter()
    for i in range(steps):
        if i and i % 500 == 0:
            env.set_task(tasks[(i // 500) % 50])
            env.reset()
        env.step(rng.uniform(-1, 1, 4))
    return steps / (time.perf_counter() - t)


def scripted_mjx(overrides: dict, horizon: int, n_tasks: int) -> dict:
    import jax
    import jax.numpy as jnp
    from hyperjax_envs.metaworld.pick_place import ML1PickPlace
    from hyperjax_envs.metaworld.scripted import pick_place_action

    out = {}
    for split in ("train", "test"):
        env = ML1PickPlace(split=split, **overrides)
        task = jax.vmap(env.task)(jnp.arange(n_tasks))

        @jax.jit
        def episode(task, env=env):
            keys = jax.random.split(jax.random.key(0), n_tasks)
            state, obs = jax.vmap(env.reset)(keys, task)

            def body(carry, _):
                s, o = carry
                a = jax.vmap(pick_place_action)(o, s.task.vec[:, 3:6])
                s, o, _, _ = jax.vmap(env.step)(keys, s, a)
                return (s, o), s.success

            _, success = jax.lax.scan(body, (state, obs), None, length=min(horizon, env.episode_length))
            return success

        t = time.perf_counter()
        out[split] = (*outcomes(np.asarray(jax.block_until_ready(episode(task)))), time.perf_counter() - t)
        print_scripted("MJX", {split: out[split]})
    return out


def scripted_native(horizon: int, n_tasks: int) -> dict:
    from hyperjax_envs.metaworld import native
    from metaworld.policies import SawyerPickPlaceV3Policy

    policy, out = SawyerPickPlaceV3Policy(), {}
    for split in ("train", "test"):
        env, tasks = native.make_ml1(split, seed=0)
        goals = native.task_rand_vecs(tasks)[:, 3:]
        success = np.zeros((min(horizon, env.max_path_length), n_tasks), bool)
        t = time.perf_counter()
        for i in range(n_tasks):
            env.set_task(tasks[i])
            obs, _ = env.reset()
            for step in range(len(success)):
                o = obs.copy()
                o[-3:] = goals[i]
                obs, _, _, _, info = env.step(policy.get_action(o))
                success[step, i] = info["success"] > 0
        out[split] = (*outcomes(success), time.perf_counter() - t)
    return out


def outcomes(success: np.ndarray) -> tuple:
    """(steps, tasks) per-step success -> success in any step, at the last step, and the first step
    of success per task (1-based; 0 where the task never succeeds)."""
    any_s = success.any(axis=0)
    return any_s, success[-1], np.where(any_s, success.argmax(axis=0) + 1, 0), len(success)


def print_scripted(label: str, res: dict) -> None:
    print(f"| {label} | split | success in any step | success at the last step | first success step (median, max) | "
          "wall s |")
    print("|---|---|---|---|---|---|")
    for split, (any_s, last, first, horizon, wall) in res.items():
        hit = first[any_s]
        steps = f"{np.median(hit):.0f}, {hit.max()}" if hit.size else "-"
        print(f"| {label} | {split} | {any_s.mean():.2f} ({any_s.sum()}/{any_s.size}) | {last.mean():.2f} "
              f"(step {horizon}) | {steps} | {wall:.1f} |")
    for split, (any_s, *_) in res.items():
        print(f"{label} {split} failed tasks: {np.flatnonzero(~any_s).tolist()}", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=50, help="env steps per timed call (MJX)")
    p.add_argument("--native", action="store_true", help="time native Meta-World instead (one core)")
    p.add_argument("--native-steps", type=int, default=2000)
    p.add_argument("--host", action="store_true", help="time ml1_pick_place_native from a jitted scan")
    p.add_argument("--workers", type=int, nargs="+", default=[0, os.cpu_count() or 1],
                   help="host: processes stepping the batch (0: this process)")
    p.add_argument("--host-env", default="ml1_pick_place_native", choices=["ml1_pick_place_native", "ml10_native"],
                   help="host: which native env (ml10_native: the ten training classes, one block each)")
    p.add_argument("--scripted", action="store_true", help="scripted policy's success over 50+50 tasks")
    p.add_argument("--horizon", type=int, default=500, help="scripted: env steps per episode (at most 500)")
    p.add_argument("--tasks", type=int, default=50, help="scripted: the first N variations of each split")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="ML1PickPlace fields")
    args = p.parse_args(argv)
    if not 1 <= args.tasks <= 50 or args.horizon < 1:
        p.error("--tasks must be 1-50 and --horizon at least 1")
    try:
        overrides = parse_sets(args.set)
        if args.native or args.host:
            from hyperjax_envs.metaworld import native

            if not native.available():
                raise ImportError("native Meta-World is not installed: run `make metaworld`")
            if args.host:
                print("| native Meta-World from the compiled loop | envs | workers | env-steps/s |")
                print("|---|---|---|---|")
                for n in args.envs:
                    for w in args.workers:
                        sps = bench_host(args.host_env, n, args.steps, w)
                        print(f"| {args.host_env} | {n} | {w} | {sps:,.0f} |", flush=True)
                return 0
            if args.scripted:
                print_scripted("native", scripted_native(args.horizon, args.tasks))
                return 0
            rows = [(f"native, {name}", bench_native(args.native_steps, arr)) for name, arr in
                    (("array contacts (shim)", True), ("per-contact loop (metaworld)", False))]
            print("| ML1 pick-place-v3, native Meta-World, 1 process | env-steps/s |")
            print("|---|---|")
            for name, sps in rows:
                print(f"| {name} | {sps:,.0f} |")
            return 0
        import jax

        print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, overrides {overrides}", flush=True)
        if args.scripted:
            res = scripted_mjx(overrides, args.horizon, args.tasks)
            print("all splits:")
            print_scripted("MJX", res)
            return 0
        print("| envs | env-steps/s | compile s |")
        print("|---|---|---|")
        for n in args.envs:
            sps, comp = bench_mjx(n, args.steps, overrides)
            print(f"| {n} | {sps:,.0f} | {comp:.1f} |", flush=True)
    except (ImportError, ValueError, TypeError) as e:
        print(f"bench_metaworld: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
