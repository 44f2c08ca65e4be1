"""FiLM: the base network has its own kernels; the hypernetwork generates a per-unit scale and bias
for every layer from the embedding `e`:

    h_l = (h_{l-1} @ kernel_l) * scale_l(z) + bias_l(z),   tanh after hidden layers,
    scale_l(z) = z . heads_l.scale.w + heads_l.scale.b,   bias_l(z) likewise,

with z as in networks/hypernetwork.py (e, or one tanh hidden layer). Params:

    {"base":  {layer: {"kernel": (in, out)}},
     "heads": {layer: {"scale": {"w": (dx, out), "b": (out,)}, "bias": {"w": (dx, out), "b": (out,)}}},
     "hidden": {"kernel": (dz, H), "bias": (H,)}}          # only with a hidden layer

FiLM never forms per-sample weights (its generated parameters are (B, out) vectors), so it has a
single apply. `film_generate` gives the equivalent per-sample base pytree (kernel * scale, bias) of
networks/base.py, which `jax.vmap(base_apply)` runs to the same output.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
from flax import linen as nn

from hyperjax.config import PolicyConfig
from hyperjax.initialisers import hyperinit
from hyperjax.initialisers.base import as_template
from hyperjax.networks.base import base_shapes, layer_names
from hyperjax.networks.hypernetwork import generate_from_features, hyper_features, init_hidden


def film_modulation(theta, e: jax.Array):
    """{layer: {"scale": (B, out), "bias": (B, out)}} from e (B, dz)."""
    return generate_from_features(theta["heads"], hyper_features(theta, e))


def film_apply(theta, x: jax.Array, e: jax.Array) -> jax.Array:
    """x (B, w0), e (B, dz) -> (B, out)."""
    mod = film_modulation(theta, e)
    names = layer_names(len(theta["base"]))
    for name in names:
        x = (x @ theta["base"][name]["kernel"]) * mod[name]["scale"] + mod[name]["bias"]
        if name != names[-1]:
            x = jnp.tanh(x)
    return x


def film_generate(theta, e: jax.Array):
    """The equivalent per-sample base parameters: kernel (B, in, out) = kernel * scale, bias (B, out)."""
    mod = film_modulation(theta, e)
    return {name: {"kernel": layer["kernel"][None] * mod[name]["scale"][:, None, :],
                   "bias": mod[name]["bias"]} for name, layer in theta["base"].items()}


class FiLMBase(nn.Module):
    """`__call__(x (..., w0), e (..., dz)) -> (..., out_dim)`; `generate(e)` -> equivalent base params."""

    widths: Sequence[int]
    out_dim: int
    in_dim: int  # dz
    scheme: Callable  # FiLM scheme: (key, template, f, dx) -> {"base": ..., "heads": ...}
    f: Callable
    hidden: int = 0
    hidden_kernel_init: Callable = nn.initializers.lecun_normal()

    @classmethod
    def from_config(cls, config: PolicyConfig, widths, out_dim: int, head_gain: float, name: str | None = None):
        scheme, f = hyperinit.from_config(config, head_gain)
        return cls(tuple(widths), out_dim, config.latent_embedding_dim, scheme, f, hidden=config.hyper_hidden,
                   hidden_kernel_init=hyperinit.hidden_init(config), name=name)

    def setup(self):
        dx = self.hidden or self.in_dim
        if self.hidden:
            self.hidden_params = self.param("hidden", init_hidden, self.hidden_kernel_init, self.in_dim,
                                            self.hidden)
        template = as_template(base_shapes(self.widths, self.out_dim))
        # base kernels and heads come from one draw of the scheme (FiLM + Bias-HyperInit ties them):
        # both params draw it from the same key (flax also traces init functions at apply, key unused)
        key = self.make_rng("params") if self.is_initializing() else jax.random.key(0)
        self.base = self.param("base", lambda _: self.scheme(key, template, self.f, dx)["base"])
        self.heads = self.param("heads", lambda _: self.scheme(key, template, self.f, dx)["heads"])

    def theta(self):
        theta = {"base": self.base, "heads": self.heads}
        return {**theta, "hidden": self.hidden_params} if self.hidden else theta

    def generate(self, e: jax.Array):
        return film_generate(self.theta(), e)

    def __call__(self, x: jax.Array, e: jax.Array) -> jax.Array:
        lead = x.shape[:-1]
        x, e = x.reshape(-1, x.shape[-1]), jnp.broadcast_to(e, (*lead, e.shape[-1])).reshape(-1, e.shape[-1])
        return film_apply(self.theta(), x, e).reshape(*lead, self.out_dim)
