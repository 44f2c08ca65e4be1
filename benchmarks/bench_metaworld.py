"""Raw env-steps/s of ML1 Pick-Place: MJX (batched, random actions) and native Meta-World (one core).

    python benchmarks/bench_metaworld.py                        # MJX at 1024 / 4096 / 16384 envs
    python benchmarks/bench_metaworld.py --envs 16 64 --steps 20
    python benchmarks/bench_metaworld.py --native               # native Meta-World, per core
    python benchmarks/bench_metaworld.py --set iterations=4 ls_iterations=10

MJX: `envs` environments on distinct train tasks, `steps` env steps (5 physics steps each) of
uniform random actions in one jitted `lax.scan`, timed after a compiled warm-up call; compile time
is the first call's. Native: one `metaworld` env in this process (the shim of
`hyperjax_envs.metaworld.native`), uniform random actions, resets every 500 steps, with the
shim's array-based `touching_object` and with metaworld's own per-contact loop.
Prints one table (markdown).
"""

from __future__ import annotations

import argparse
import sys
import time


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
    import numpy as np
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=50, help="env steps per timed call (MJX)")
    p.add_argument("--native", action="store_true", help="time native Meta-World instead (one core)")
    p.add_argument("--native-steps", type=int, default=2000)
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="ML1PickPlace fields")
    args = p.parse_args(argv)
    try:
        overrides = parse_sets(args.set)
        if args.native:
            from hyperjax_envs.metaworld import native

            if not native.available():
                raise ImportError("native Meta-World is not installed: run `make metaworld`")
            rows = [(f"native, {name}", bench_native(args.native_steps, arr)) for name, arr in
                    (("array contacts (shim)", True), ("per-contact loop (metaworld)", False))]
            print("| ML1 pick-place-v3, native Meta-World, 1 process | env-steps/s |")
            print("|---|---|")
            for name, sps in rows:
                print(f"| {name} | {sps:,.0f} |")
            return 0
        import jax

        print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, overrides {overrides}", flush=True)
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
