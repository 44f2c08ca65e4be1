"""The base network's own initialisers `f`, in flax's `(key, shape, dtype) -> array` form.

Kernels are `(fan_in, fan_out)`: column `o` holds the weights of output unit `o`.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import linen as nn

TANH_GAIN = 5.0 / 3.0


def normc(gain: float = 1.0):
    """Draw N(0, 1), then rescale each output unit's weight vector to L2 norm `gain`."""

    def init(key, shape, dtype=jnp.float32):
        w = jax.random.normal(key, shape, dtype)
        return gain * w / jnp.linalg.norm(w, axis=0, keepdims=True)

    return init


def _gram_schmidt(a: jax.Array) -> jax.Array:
    """Orthonormalise the columns of `a (n, k)`, k <= n, by modified Gram-Schmidt, twice.

    Matmul-only, so it batches under `vmap`: jax 0.10's batched CPU QR (`geqrf`) deadlocks when
    seeds are vmapped. The R of Gram-Schmidt has a positive diagonal, so for Gaussian `a` the
    result is Haar-distributed, as QR with the usual sign fix."""

    def project_out(q, i):
        col = q[:, i] / jnp.linalg.norm(q[:, i])
        later = jnp.arange(q.shape[1]) > i
        q = q - jnp.where(later, col @ q, 0.0)[None, :] * col[:, None]
        return q.at[:, i].set(col), None

    for _ in range(2):  # "twice is enough" for float32 orthogonality
        a, _ = jax.lax.scan(project_out, a, jnp.arange(a.shape[1]))
    return a


def orthogonal(gain: float = 1.0):
    """Orthogonal init for `(in, out)` kernels (rows or columns orthonormal), scaled by `gain`."""

    def init(key, shape, dtype=jnp.float32):
        n_rows, n_cols = shape[0], math.prod(shape[1:])
        tall = n_rows >= n_cols
        a = jax.random.normal(key, (n_rows, n_cols) if tall else (n_cols, n_rows), jnp.float32)
        q = _gram_schmidt(a)
        q = q if tall else q.T
        return (gain * q).reshape(shape).astype(dtype)

    return init


def kaiming(gain: float = 1.0):
    """Kaiming-uniform over fan-in (PyTorch's nn.Linear default when gain = 1/sqrt(3))."""
    return nn.initializers.variance_scaling(gain**2, "fan_in", "uniform")


BASE_INITIALISERS = {"normc": normc, "orthogonal": orthogonal, "kaiming": kaiming}


# --- f on a whole pytree ---------------------------------------------------------------------
# A *template* is a parameter pytree whose leaves are `jax.ShapeDtypeStruct`s (or arrays). A base
# initialiser `f(key, template) -> params` draws every leaf of it; the hypernetwork schemes take
# `f` as an argument, so they never need to know how the base network is initialised.


def _is_shape(x) -> bool:
    return isinstance(x, tuple) and all(isinstance(d, int) for d in x)


def as_template(tree, dtype=jnp.float32):
    """Shapes (`base_shapes(...)`), arrays or ShapeDtypeStructs -> a pytree of ShapeDtypeStructs."""

    def leaf(x):
        if _is_shape(x):
            return jax.ShapeDtypeStruct(x, dtype)
        return jax.ShapeDtypeStruct(x.shape, x.dtype)

    return jax.tree.map(leaf, tree, is_leaf=_is_shape)


def base_init(hidden, head, bias=nn.initializers.zeros, head_name: str = "head"):
    """f: `hidden` on every kernel, `head` on the kernel of layer `head_name`, `bias` on 1-d leaves.

    `hidden`, `head` and `bias` are flax initialisers `(key, shape, dtype) -> array`. Works for any
    pytree of `{layer: {"kernel": (in, out), "bias": (out,)}}` (any number of layers and widths).
    """

    def f(key, template):
        flat, treedef = jax.tree_util.tree_flatten_with_path(as_template(template))
        keys = jax.random.split(key, len(flat))
        leaves = []
        for k, (path, t) in zip(keys, flat, strict=True):
            init = bias if len(t.shape) == 1 else head if path[0].key == head_name else hidden
            leaves.append(init(k, t.shape, t.dtype))
        return jax.tree.unflatten(treedef, leaves)

    return f


def normc_init(hidden_gain: float = TANH_GAIN, head_gain: float = 1.0):
    """VariBAD's f: normc with `hidden_gain` on hidden kernels, `head_gain` on the head, biases 0."""
    return base_init(normc(hidden_gain), normc(head_gain))
