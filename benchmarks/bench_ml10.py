"""Raw env-steps/s of Meta-World ML10's task classes: MJX per class and for the mixed train distribution, and
native Meta-World per class (one core).

    python benchmarks/bench_ml10.py                         # MJX, every class at 1024 envs, then the mixture
    python benchmarks/bench_ml10.py --envs 64 --steps 10 --classes reach-v3 door-open-v3
    python benchmarks/bench_ml10.py --native                # native Meta-World, every class, one core
    python benchmarks/bench_ml10.py --all-pairs --no-mixture   # MJX colliding every candidate pair (no census)
    python benchmarks/bench_ml10.py --no-mixture --solver 10 10   # the solver's caps (Meta-World's: 50 / 50)

MJX: `envs` environments of one class on its task variations (the mixture: ML10's train split, `envs` trials
divided among the ten classes as the trainer divides them), `steps` env steps (5 physics steps each) of uniform
random actions in one jitted `lax.scan`, timed after a compiled warm-up call; compile time is the first call's.
Native: one `metaworld` env in this process (the MuJoCo-4 shim of `hyperjax_envs.metaworld.native`), uniform
random actions, a reset every 500 steps. Prints one markdown table.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def timed(run, state, key):
    import jax

    t = time.perf_counter()
    state, r = run(state, key)
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    state, r = run(state, jax.random.fold_in(key, 1))
    jax.block_until_ready(r)
    return compile_s, time.perf_counter() - t


def bench_class(name: str, split: str, n_envs: int, steps: int, solver: tuple[int, int],
                hand_mesh: bool = False) -> tuple[float, float]:
    import jax
    import jax.numpy as jnp
    from hyperjax_envs.metaworld import tasks
    from hyperjax_envs.metaworld.families import FAMILIES
    from hyperjax_envs.metaworld.sawyer import Sawyer

    env = Sawyer(FAMILIES[name], tuple(map(tuple, tasks.ml10_rand_vecs(0, split)[name].tolist())),
                 hand_mesh_collision=hand_mesh, iterations=solver[0], ls_iterations=solver[1])
    task = jax.vmap(env.task)(jnp.arange(n_envs) % tasks.N_TASKS)
    state, _ = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), n_envs), task)

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (n_envs, 4), minval=-1.0, maxval=1.0)
            s, _, r, _ = jax.vmap(env.step)(jax.random.split(k, n_envs), s, a)
            return s, r.sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    compile_s, run_s = timed(run, state, jax.random.key(1))
    return compile_s, n_envs * steps / run_s


def bench_mixture(n_envs: int, steps: int) -> tuple[float, float]:
    import jax
    from hyperjax_envs import trial_of
    from hyperjax_envs.metaworld.ml10 import ML10

    trial = trial_of(ML10())
    state, _ = jax.jit(trial.reset_batch)(jax.random.split(jax.random.key(0), n_envs))

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (n_envs, 4), minval=-1.0, maxval=1.0)
            s, ts = trial.step_batch(s, a)
            return s, ts.reward.sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    compile_s, run_s = timed(run, state, jax.random.key(1))
    return compile_s, n_envs * steps / run_s


def bench_native(name: str, split: str, steps: int) -> float:
    import metaworld
    from hyperjax_envs.metaworld import native

    native.apply_compat()
    bench = metaworld.ML10(seed=0)
    classes = bench.train_classes if split == "train" else bench.test_classes
    env = classes[name]()
    env.set_task(next(t for t in (bench.train_tasks if split == "train" else bench.test_tasks) if t.env_name == name))
    rng = np.random.default_rng(0)
    env.reset()
    t = time.perf_counter()
    for i in range(steps):
        if i and i % 500 == 0:
            env.reset()
        env.step(rng.uniform(-1, 1, 4))
    return steps / (time.perf_counter() - t)


def main(argv=None) -> int:
    from hyperjax_envs.metaworld import tasks

    every = [(n, "train") for n in tasks.ML10_TRAIN] + [(n, "test") for n in tasks.ML10_TEST]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=50, help="env steps per timed call (MJX)")
    p.add_argument("--classes", nargs="+", default=[n for n, _ in every], help="metaworld env names")
    p.add_argument("--no-mixture", action="store_true", help="skip the mixed train distribution")
    p.add_argument("--native", action="store_true", help="time native Meta-World instead (one core)")
    p.add_argument("--native-steps", type=int, default=2000)
    p.add_argument("--all-pairs", action="store_true",
                   help="MJX: collide every candidate body pair (no contact census, `contacts.TOUCHING`)")
    p.add_argument("--solver", nargs=2, type=int, default=(50, 50), metavar=("ITERATIONS", "LS_ITERATIONS"),
                   help="MJX: the Newton solver's iteration and line-search caps of the per-class runs (the mixture "
                        "keeps the registered 50 / 50)")
    p.add_argument("--hand-mesh", action="store_true",
                   help="MJX: the per-class runs collide the hand mesh where the census saw it touch "
                        "(`hand_mesh_collision`; not with --all-pairs, which has no census)")
    args = p.parse_args(argv)
    if args.hand_mesh and args.all_pairs:
        print("--hand-mesh needs the census; drop --all-pairs", file=sys.stderr)
        return 2
    split_of = dict(every)
    unknown = [c for c in args.classes if c not in split_of]
    if unknown:
        print(f"unknown class {unknown[0]!r}; valid: {', '.join(split_of)}", file=sys.stderr)
        return 2
    if args.native:
        print("| class | native env-steps/s (one core) |\n|---|---:|")
        for name in args.classes:
            print(f"| {name} | {bench_native(name, split_of[name], args.native_steps):,.0f} |", flush=True)
        return 0
    import jax
    from hyperjax_envs.metaworld import contacts
    from mujoco.mjx._src import collision_driver

    if args.all_pairs:
        contacts.TOUCHING.clear()  # `Family.model` then excludes no pair
    from hyperjax_envs.metaworld.families import FAMILIES

    pairs = "every candidate pair" if args.all_pairs else "the census's pairs"
    pairs += ", the hand mesh" if args.hand_mesh else ""
    print(f"device: {jax.devices()[0].device_kind}, {args.envs} envs, {args.steps} steps per call, {pairs}, "
          f"solver caps {args.solver[0]} / {args.solver[1]}")
    print("| class | geom pairs | compile s | MJX env-steps/s |\n|---|---:|---:|---:|")
    for name in args.classes:
        n_pairs = len(list(collision_driver.geom_pairs(FAMILIES[name].model(args.hand_mesh, 50, 50))))
        compile_s, sps = bench_class(name, split_of[name], args.envs, args.steps, tuple(args.solver), args.hand_mesh)
        print(f"| {name} | {n_pairs} | {compile_s:.0f} | {sps:,.0f} |", flush=True)
    if not args.no_mixture:
        compile_s, sps = bench_mixture(args.envs, args.steps)
        print(f"| ML10 train mixture | | {compile_s:.0f} | {sps:,.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
