"""VariBAD's GRU over whole trials, forward + backward, two ways (a candidate for issue 7's "unfused GRU steps"):

  cell     flax's `nn.GRUCell` in a `lax.scan`, what `VAE.posteriors` runs: per step, six small GEMMs
           (three gates, from the input and from h) and as many weight-gradient GEMMs in the backward pass
  hoisted  the same arithmetic with the three input projections of all steps as one GEMM before the loop
           and the three recurrent ones merged into one GEMM per step
  cell_uU  the cell path with `lax.scan(..., unroll=U)`: U steps per loop iteration

Prints the median ms per call of each and their largest difference. The VAE's 3 steps per update are 14% of an
ant_dir_bias update on an H200 at 25-step rollouts (BENCHMARKS.md, session 16). On the 2-core CPU the hoisted
form is not faster (4-12% slower at both sizes below); unroll 4-8 gains 6-12% at ant's size, near the
machine's run-to-run noise, and loses 40-90% at grid's. On an H200 (session 17) at ant's size: cell 17.1 ms,
hoisted 12.4 ms, unroll 4 11.6 ms, unroll 8 10.5 ms. So the MuJoCo experiments run the cell with unroll 8
(`vae_gru_unroll`), Grid-World with 1, and the hoisted form stays here:

    python benchmarks/bench_gru.py                                # ant_dir_bias's VAE batch: 25 trials x 400 steps
    python benchmarks/bench_gru.py --trials 32 --steps 60 --gru 64  # grid_bias's
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
from flax import linen as nn


def cell_scan(cell: nn.GRUCell, params, h0, xs, unroll: int = 1):
    def step(h, x):
        h, _ = cell.apply({"params": params}, h, x)
        return h, h

    return jax.lax.scan(step, h0, xs, unroll=unroll)[1]


def hoisted_scan(params, h0, xs):
    gates_i, gates_h = ("ir", "iz", "in"), ("hr", "hz", "hn")
    wi = jnp.concatenate([params[g]["kernel"] for g in gates_i], axis=1)
    bi = jnp.concatenate([params[g]["bias"] for g in gates_i])
    wh = jnp.concatenate([params[g]["kernel"] for g in gates_h], axis=1)
    x_r, x_z, x_n = jnp.split(xs @ wi + bi, 3, axis=-1)

    def step(h, x):
        xr, xz, xn = x
        hr, hz, hn = jnp.split(h @ wh, 3, axis=-1)
        r, z = jax.nn.sigmoid(xr + hr), jax.nn.sigmoid(xz + hz)
        n = jnp.tanh(xn + r * (hn + params["hn"]["bias"]))
        h = (1.0 - z) * n + z * h
        return h, h

    return jax.lax.scan(step, h0, (x_r, x_z, x_n))[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=25, help="batch: vae_batch_trials")
    parser.add_argument("--steps", type=int, default=400, help="trial length")
    parser.add_argument("--gru", type=int, default=256, help="gru_size")
    parser.add_argument("--inputs", type=int, default=48, help="GRU input width: 3 x embed_dim")
    parser.add_argument("--unroll", type=int, nargs="*", default=[4, 8],
                        help="also the cell path with lax.scan(unroll=U)")
    parser.add_argument("--reps", type=int, default=20)
    args = parser.parse_args()
    print(f"jax {jax.__version__} on {jax.default_backend()}: {jax.devices()[0].device_kind}")

    key = jax.random.key(0)
    cell = nn.GRUCell(args.gru)
    h0 = jnp.zeros((args.trials, args.gru))
    xs = jax.random.normal(key, (args.steps, args.trials, args.inputs))
    params = cell.init(key, h0, xs[0])["params"]
    paths = {"cell": lambda p, x: cell_scan(cell, p, h0, x), "hoisted": lambda p, x: hoisted_scan(p, h0, x)}
    paths |= {f"cell_u{u}": lambda p, x, u=u: cell_scan(cell, p, h0, x, u) for u in args.unroll}
    out = {n: jax.jit(f)(params, xs) for n, f in paths.items()}
    for n in list(paths)[1:]:
        print(f"largest |cell - {n}| over the hidden states: {float(jnp.abs(out['cell'] - out[n]).max()):.2e}")
    grads = {n: jax.jit(jax.grad(lambda p, x, f=f: jnp.sum(jnp.sin(f(p, x))))) for n, f in paths.items()}
    times = {n: [] for n in grads}
    for g in grads.values():
        jax.block_until_ready(g(params, xs))
    for _ in range(args.reps):  # interleaved, so drifts in machine speed hit both
        for n, g in grads.items():
            t0 = time.perf_counter()
            jax.block_until_ready(g(params, xs))
            times[n].append(time.perf_counter() - t0)
    for n, ts in times.items():
        print(f"{n:8s} {args.trials} trials x {args.steps} steps, GRU {args.gru}: "
              f"{statistics.median(ts) * 1e3:8.2f} ms forward + backward (median of {args.reps})")


if __name__ == "__main__":
    main()
