"""The base network: a three-layer tanh MLP whose parameters are a plain pytree.

The state encoder (Linear -> tanh, width = first base width) feeds it; the base network maps that
state embedding `(B, widths[0])` through `widths[1:]` to the output. Its parameter pytree is

    {"hidden_0": {"kernel": (w0, w1), "bias": (w1,)},
     "hidden_1": {"kernel": (w1, w2), "bias": (w2,)},
     "head":     {"kernel": (w2, out), "bias": (out,)}}

— exactly what `BaseMLP.apply({"params": base_params}, x)` accepts, whether the parameters were
learned directly (standard architecture) or generated per sample by a hypernetwork.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
from flax import linen as nn

BASE_SIZES: dict[str, tuple[int, int, int]] = {
    "XS": (64, 64, 32),
    "S": (128, 64, 64),
    "M": (128, 128, 64),
    "L": (256, 128, 128),
    "XL": (256, 256, 128),
    "XXL": (1024, 512, 512),
}


def layer_names(n_layers: int) -> list[str]:
    return [f"hidden_{i}" for i in range(n_layers - 1)] + ["head"]


def base_shapes(widths: Sequence[int], out_dim: int) -> dict[str, dict[str, tuple[int, ...]]]:
    """The base parameter pytree's leaf shapes for state-embedding width `widths[0]`."""
    dims = [*widths, out_dim]
    names = layer_names(len(dims) - 1)
    return {n: {"kernel": (dims[i], dims[i + 1]), "bias": (dims[i + 1],)} for i, n in enumerate(names)}


def count_params(tree) -> int:
    return int(sum(x.size for x in jax.tree.leaves(tree)))


class BaseMLP(nn.Module):
    """tanh MLP over the state embedding; `features` = (w1, ..., out)."""

    features: Sequence[int]
    kernel_init: Callable = nn.initializers.lecun_normal()
    head_init: Callable = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        names = layer_names(len(self.features))
        for name, f in zip(names[:-1], self.features[:-1], strict=True):
            x = jnp.tanh(nn.Dense(f, kernel_init=self.kernel_init, bias_init=nn.initializers.zeros, name=name)(x))
        return nn.Dense(self.features[-1], kernel_init=self.head_init, bias_init=nn.initializers.zeros, name="head")(x)


def base_apply(base_params, x: jax.Array) -> jax.Array:
    """Apply the base network given its parameter pytree; `x` (..., w0) -> (..., out)."""
    features = [base_params[n]["bias"].shape[-1] for n in layer_names(len(base_params))]
    return BaseMLP(features, parent=None).apply({"params": base_params}, x)  # unbound, also inside a module
