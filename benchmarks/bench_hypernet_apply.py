"""Fused vs materialised hypernetwork apply, forward + backward (SPEC section 6).

    python benchmarks/bench_hypernet_apply.py                  # CPU: batch 4096
    python benchmarks/bench_hypernet_apply.py --batch 4096 32768 --repeats 20

Cases: `layer`, one generated 256 x 256 layer; `xl`, the full XL actor base network
(256 -> 256 -> 128 -> 6, 99,462 generated parameters); both from a linear hypernetwork on a 10-d
embedding. `materialised` forms per-sample weights (B, in, out) and runs `jax.vmap(base_apply)`;
`fused slices` / `fused outer` are the two contraction orders of `fused_dense`. The timed
step is `jax.value_and_grad` of a scalar loss w.r.t. the hypernetwork parameters and both inputs.
Compile time is reported separately; steady state is the median of `--repeats` calls after one
warm-up call, each ended by `block_until_ready`. On a GPU the default batches are 4096 and 32768.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax.initialisers.base import kaiming
from hyperjax.initialisers.hyperinit import naive
from hyperjax.networks.base import BASE_SIZES, base_shapes
from hyperjax.networks.hypernetwork import fused_apply, init_theta, materialised_apply

DZ = 10
CASES = {
    "layer": ((256,), 256),  # base_shapes((256,), 256): one generated layer, 256 x 256 + 256
    "xl": (BASE_SIZES["XL"], 6),  # the XL actor
}


def make_step(apply):
    def loss(theta, x, e):
        return jnp.mean(jnp.square(apply(theta, x, e)))

    return jax.jit(jax.value_and_grad(loss, argnums=(0, 1, 2)))


def time_step(step, args, repeats: int) -> tuple[float, float]:
    """(compile seconds, median steady-state seconds)."""
    t0 = time.perf_counter()
    compiled = step.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, nargs="+", default=None,
                        help="batch sizes (default: 4096 on CPU, 4096 and 32768 on GPU)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = parser.parse_args()

    device = jax.devices()[0]
    batches = args.batch or ([4096] if device.platform == "cpu" else [4096, 32768])
    print(f"jax {jax.__version__}, device {device.platform}: {device.device_kind}, "
          f"{jax.device_count()} device(s); fwd+bwd, median of {args.repeats}")
    print(f"{'case':6s} {'batch':>6s} {'path':13s} {'compile s':>9s} {'step ms':>9s} {'speed-up':>8s}")
    rng = np.random.default_rng(0)
    for case in args.cases:
        widths, out_dim = CASES[case]
        theta = init_theta(jax.random.key(0), base_shapes(widths, out_dim), naive(kaiming(1.0)), None, DZ)
        for batch in batches:
            x = jnp.asarray(rng.normal(size=(batch, widths[0])), jnp.float32)
            e = jnp.asarray(np.tanh(rng.normal(size=(batch, DZ))), jnp.float32)
            results = {}
            paths = [("materialised", materialised_apply)] + [
                (f"fused {order}", functools.partial(fused_apply, order=order)) for order in ("slices", "outer")]
            for path, apply in paths:
                results[path] = time_step(make_step(apply), (theta, x, e), args.repeats)
            for path, (compile_s, step_s) in results.items():
                speedup = results["materialised"][1] / step_s
                print(f"{case:6s} {batch:6d} {path:13s} {compile_s:9.2f} {1e3 * step_s:9.2f} {speedup:7.1f}x",
                      flush=True)


if __name__ == "__main__":
    main()
