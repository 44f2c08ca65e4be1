"""Raw env-steps/s of ML1 Pick-Place: MJX (batched, random actions) and native Meta-World (one core).

    python benchmarks/bench_metaworld.py                        # MJX at 1024 / 4096 / 16384 envs
    python benchmarks/bench_metaworld.py --envs 16 64 --steps 20
    python benchmarks/bench_metaworld.py --native               # native Meta-World, per core
    python benchmarks/bench_metaworld.py --set iterations=4 ls_iterations=10
    python benchmarks/bench_metaworld.py --scripted [--native]  # scripted policy's success, 50+50 tasks

MJX: `envs` environments on distinct train tasks, `steps` env steps (5 physics steps each) of
uniform random actions in one jitted `lax.scan`, timed after a compiled warm-up call; compile time
is the first call's. Native: one `metaworld` env in this process (the shim of
`hyperjax_envs.metaworld.native`), uniform random actions, resets every 500 steps, with the
shim's array-based `touching_object` and with metaworld's own per-contact loop.
Scripted: Meta-World's scripted pick-place policy (given the goal) for one 500-step episode on
each of the 50 train and 50 test variations of ML1 (seed 0); success as the reference counts it
(`info["success"]` in any step of the episode) and at the episode's last step.
Prints one table (markdown).
"""

from __future__ import annotations

import argparse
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


def scripted_mjx(overrides: dict) -> dict:
    import jax
    import jax.numpy as jnp
    from hyperjax_envs.metaworld.pick_place import ML1PickPlace
    from hyperjax_envs.metaworld.scripted import pick_place_action

    out = {}
    for split in ("train", "test"):
        env = ML1PickPlace(split=split, **overrides)
        task = jax.vmap(env.task)(jnp.arange(50))

        @jax.jit
        def episode(task, env=env):
            state, obs = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), 50), task)

            def body(carry, _):
                s, o, any_s = carry
                a = jax.vmap(pick_place_action)(o, s.task.vec[:, 3:6])
                s, o, _, _ = jax.vmap(env.step)(jax.random.split(jax.random.key(0), 50), s, a)
                return (s, o, any_s | s.success), None

            (s, _, any_s), _ = jax.lax.scan(body, (state, obs, jnp.zeros(50, bool)), None, length=env.episode_length)
            return any_s, s.success

        t = time.perf_counter()
        any_s, last = jax.block_until_ready(episode(task))
        out[split] = (np.asarray(any_s), np.asarray(last), time.perf_counter() - t)
    return out


def scripted_native() -> dict:
    from hyperjax_envs.metaworld import native
    from metaworld.policies import SawyerPickPlaceV3Policy

    policy, out = SawyerPickPlaceV3Policy(), {}
    for split in ("train", "test"):
        env, tasks = native.make_ml1(split, seed=0)
        goals = native.task_rand_vecs(tasks)[:, 3:]
        any_s, last = np.zeros(50, bool), np.zeros(50, bool)
        t = time.perf_counter()
        for i in range(50):
            env.set_task(tasks[i])
            obs, _ = env.reset()
            for _ in range(500):
                o = obs.copy()
                o[-3:] = goals[i]
                obs, _, _, _, info = env.step(policy.get_action(o))
                any_s[i] |= info["success"] > 0
            last[i] = info["success"] > 0
        out[split] = (any_s, last, time.perf_counter() - t)
    return out


def print_scripted(label: str, res: dict) -> None:
    print(f"| {label} | split | success in any step | success at step 500 | wall s |")
    print("|---|---|---|---|---|")
    for split, (any_s, last, wall) in res.items():
        print(f"| {label} | {split} | {any_s.mean():.2f} ({any_s.sum()}/50) | {last.mean():.2f} | {wall:.1f} |")
    for split, (any_s, _, _) in res.items():
        print(f"{label} {split} failed tasks: {np.flatnonzero(~any_s).tolist()}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=50, help="env steps per timed call (MJX)")
    p.add_argument("--native", action="store_true", help="time native Meta-World instead (one core)")
    p.add_argument("--native-steps", type=int, default=2000)
    p.add_argument("--scripted", action="store_true", help="scripted policy's success over 50+50 tasks")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="ML1PickPlace fields")
    args = p.parse_args(argv)
    try:
        overrides = parse_sets(args.set)
        if args.native:
            from hyperjax_envs.metaworld import native

            if not native.available():
                raise ImportError("native Meta-World is not installed: run `make metaworld`")
            if args.scripted:
                print_scripted("native", scripted_native())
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
            print_scripted("MJX", scripted_mjx(overrides))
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
