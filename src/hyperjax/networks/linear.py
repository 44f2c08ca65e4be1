"""PyTorch's default `nn.Linear` as a flax module: the reference's embedding layers.

VariBAD and the authors' fork build their state, action, reward and latent embeddings from `nn.Linear`
with PyTorch's default initialisation: the kernel is Kaiming-uniform with a = sqrt(5) and the bias
uniform over the same fan-in, which are both U(-1/sqrt(fan_in), 1/sqrt(fan_in)). Flax's `nn.Dense`
cannot draw a bias from the fan-in (its bias initialiser sees only the bias's shape), so this module
creates the same `{"kernel": (in, out), "bias": (out,)}` parameters itself.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import linen as nn


def uniform(bound: float):
    """A flax initialiser drawing U(-bound, bound)."""

    def init(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class TorchLinear(nn.Module):
    """`x @ kernel (+ bias)` with kernel and bias ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)).

    `fan_in` defaults to `x.shape[-1]`; give it where this layer is one block of a larger Linear over a
    concatenation (the bound is that of the whole layer)."""

    features: int
    use_bias: bool = True
    fan_in: int | None = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        init = uniform(1.0 / math.sqrt(self.fan_in or x.shape[-1]))
        y = x @ self.param("kernel", init, (x.shape[-1], self.features))
        return y + self.param("bias", init, (self.features,)) if self.use_bias else y
