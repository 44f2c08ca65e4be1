"""The hypernetwork: all parameters of the base network generated from the embedding `e`.

    z = e                                   (linear hypernetwork, cfg.hyper_hidden = 0)
    z = tanh(e @ hidden.kernel + hidden.bias)   (one hidden layer of width cfg.hyper_hidden)
    phi_l = z . heads_l.w + heads_l.b       for every leaf l of the base pytree (networks/base.py)

`theta = {"heads": {layer: {"kernel": {"w": (dx, in, out), "b": (in, out)},
                            "bias":   {"w": (dx, out),     "b": (out,)}}, ...},
          "hidden": {"kernel": (dz, H), "bias": (H,)}}      # only with a hidden layer`

Two ways to apply the base network to the state embedding `x (B, w0)`:

* `materialised_apply`: `generate(theta, e)` builds per-sample base parameters (B, in, out) and
  `jax.vmap(base_apply)` runs them. Simple; memory and time O(B * in * out) per layer just to
  form the weights.
* `fused_apply` (default): since phi is linear in z, each layer's output
  `x @ (z . W + b_K) + (z . W_c + b_c)` is computed from x, z and W directly (`fused_dense` has
  two contraction orders), plus `x @ b_K + z @ W_c + b_c`. Per-sample weights never exist.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
from flax import linen as nn

from hyperjax.config import PolicyConfig
from hyperjax.initialisers import hyperinit
from hyperjax.initialisers.base import as_template
from hyperjax.initialisers.hyperinit import is_head
from hyperjax.networks.base import base_apply, base_shapes, layer_names


def hyper_features(theta, e: jax.Array) -> jax.Array:
    """The last hidden vector z of the hypernetwork: `e (B, dz) -> z (B, dx)`."""
    if "hidden" not in theta:
        return e
    return jnp.tanh(e @ theta["hidden"]["kernel"] + theta["hidden"]["bias"])


def generate_from_features(heads, z: jax.Array):
    """Base parameters from z (B, dx): each leaf (B, *leaf_shape)."""
    return jax.tree.map(lambda h: jnp.tensordot(z, h["w"], axes=1) + h["b"], heads, is_leaf=is_head)


def generate(theta, e: jax.Array):
    """h(theta, e) -> base_params, each leaf with the leading batch axes of `e`."""
    return generate_from_features(theta["heads"], hyper_features(theta, e))


def fused_dense(x: jax.Array, z: jax.Array, kernel_head, bias_head, order: str | None = None) -> jax.Array:
    """`x @ K(z) + c(z)` for the generated layer K(z) = z . W_K + b_K, c(z) = z . W_c + b_c.

    x (B, i), z (B, k), kernel_head {"w": (k, i, o), "b": (i, o)}, bias_head {"w": (k, o), "b": (o,)}
    -> (B, o); per-sample weights (B, i, o) never exist. Two contraction orders, same numbers:

    * "slices": `sum_k z_k (x @ W_K[k])`, one GEMM of x against all k slices, (B, k, o), then a
      per-sample contraction with z: the faster order on a CPU.
    * "outer": the outer product `z (x) x` (B, k*i) times W_K reshaped (k*i, o): one large GEMM, the
      better shape for a GPU.

    `order=None` takes "slices" on CPU and "outer" elsewhere (BENCHMARKS.md has both measured).
    """
    order = order or ("slices" if jax.default_backend() == "cpu" else "outer")
    if order == "slices":
        y = jnp.einsum("bk,bko->bo", z, jnp.einsum("bi,kio->bko", x, kernel_head["w"]))
    elif order == "outer":
        batch, i = x.shape
        k = z.shape[-1]
        outer = (z[:, :, None] * x[:, None, :]).reshape(batch, k * i)  # [b, k*i + j] = z_bk x_bj
        y = outer @ kernel_head["w"].reshape(k * i, -1)
    else:
        raise ValueError(f"unknown contraction order {order!r}: choose slices or outer")
    return y + x @ kernel_head["b"] + z @ bias_head["w"] + bias_head["b"]


def fused_apply(theta, x: jax.Array, e: jax.Array, order: str | None = None) -> jax.Array:
    """Base network on `x (B, w0)` with parameters generated from `e (B, dz)`; -> (B, out)."""
    z = hyper_features(theta, e)
    heads = theta["heads"]
    names = layer_names(len(heads))
    for name in names:
        x = fused_dense(x, z, heads[name]["kernel"], heads[name]["bias"], order)
        if name != names[-1]:
            x = jnp.tanh(x)
    return x


def materialised_apply(theta, x: jax.Array, e: jax.Array) -> jax.Array:
    """Same as `fused_apply`, through per-sample base parameters and `jax.vmap(base_apply)`."""
    return jax.vmap(base_apply)(generate(theta, e), x)


def init_hidden(key, kernel_init, dz: int, hidden: int):
    """The optional hidden layer: {"kernel": (dz, H) from `kernel_init`, "bias": (H,) zeros}."""
    return {"kernel": kernel_init(key, (dz, hidden)), "bias": jnp.zeros((hidden,))}


def init_theta(key, template, scheme, f, dz: int, hidden: int = 0, hidden_kernel_init=None):
    """theta for base `template`: heads from `scheme(key, template, f, dx)`, optional hidden layer."""
    key_hidden, key_heads = jax.random.split(key)
    theta = {"heads": scheme(key_heads, as_template(template), f, hidden or dz)}
    if hidden:
        theta["hidden"] = init_hidden(key_hidden, hidden_kernel_init, dz, hidden)
    return theta


class HyperBase(nn.Module):
    """A hypernetwork-generated base network; params are `theta` (see module docstring).

    `__call__(x (..., w0), e (..., dz)) -> (..., out_dim)`; `generate(e)` -> base_params per sample.
    """

    widths: Sequence[int]  # (w0, w1, w2): state-embedding width, then the hidden widths
    out_dim: int
    in_dim: int  # dz, the embedding width
    scheme: Callable  # (key, template, f, dx) -> heads (initialisers/hyperinit.py)
    f: Callable  # the base network's own initialiser, (key, template) -> base_params
    hidden: int = 0
    hidden_kernel_init: Callable = nn.initializers.lecun_normal()
    fused: bool = True

    @classmethod
    def from_config(cls, config: PolicyConfig, widths, out_dim: int, head_gain: float, name: str | None = None):
        scheme, f = hyperinit.from_config(config, head_gain)
        return cls(tuple(widths), out_dim, config.latent_embedding_dim, scheme, f, hidden=config.hyper_hidden,
                   hidden_kernel_init=hyperinit.hidden_init(config), fused=config.fused, name=name)

    @property
    def template(self):
        return as_template(base_shapes(self.widths, self.out_dim))

    def setup(self):
        dx = self.hidden or self.in_dim
        if self.hidden:
            self.hidden_params = self.param("hidden", init_hidden, self.hidden_kernel_init, self.in_dim,
                                            self.hidden)
        self.heads = self.param("heads", lambda k: self.scheme(k, self.template, self.f, dx))

    def theta(self):
        return {"heads": self.heads, **({"hidden": self.hidden_params} if self.hidden else {})}

    def generate(self, e: jax.Array):
        return generate(self.theta(), e)

    def __call__(self, x: jax.Array, e: jax.Array) -> jax.Array:
        lead = x.shape[:-1]
        x, e = x.reshape(-1, x.shape[-1]), jnp.broadcast_to(e, (*lead, e.shape[-1])).reshape(-1, e.shape[-1])
        apply = fused_apply if self.fused else materialised_apply
        return apply(self.theta(), x, e).reshape(*lead, self.out_dim)
