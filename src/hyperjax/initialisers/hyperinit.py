"""Initialisation schemes for the last (linear) hypernetwork layer, as pytree transforms.

The last hypernetwork layer generates each base leaf `phi_l` (shape `s`) from the hypernetwork's
last hidden vector `x` (the embedding `e` for a linear hypernetwork, `dim(x) = dx`):

    phi_l = x . W_l + b_l          W_l: (dx, *s),  b_l: s        (a *head* {"w": W_l, "b": b_l})

Every scheme has one signature,

    scheme(key, template, f, dx) -> heads

where `template` is the base parameter pytree (shapes only, see `initialisers.base.as_template`),
`f(key, template) -> base_params` is the base network's own initialiser, and `heads` mirrors
`template` with each leaf replaced by its head. Schemes know nothing about the architecture: what
they need of the base network they read from the template's shapes or from draws of `f`.

| scheme                  | W_l                                    | b_l              |
|-------------------------|----------------------------------------|------------------|
| `naive(init)`           | `init` over fan-in dx (Kaiming, Normc, Orthogonal) | 0    |
| `hyperfan_in()`         | U(-c, c), Var = g^2/(2 d_j dx Var(x)); bias heads g^2/(2 dx Var(x)) | 0 |
| `weight_hyperinit()`    | W_l[i] = phi_l^i, phi^i ~ f independently | 0             |
| `bias_hyperinit()`      | 0                                      | phi_l, phi ~ f   |
| `weight_bias_hyperinit()` | 0.5 * Weight-HyperInit                 | 0.5 * phi        |

FiLM schemes (`film_naive`, `film_bias_hyperinit`) have the same signature but return
`{"base": base kernels, "heads": scale/bias heads}`; they are built from the schemes above.
`from_config` is the one place where the paper's choices (which `f`, which gains) are made.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from hyperjax.config import PolicyConfig
from hyperjax.initialisers.base import BASE_INITIALISERS, as_template, normc_init

Template = Any  # pytree of jax.ShapeDtypeStruct, mirroring the base parameters
BaseInit = Callable[[jax.Array, Template], Any]  # f(key, template) -> base_params
Scheme = Callable[[jax.Array, Template, BaseInit, int], Any]  # (key, template, f, dx) -> heads


def is_head(x) -> bool:
    return isinstance(x, dict) and set(x) == {"w", "b"}


def _heads(template, w_fn, b_fn, key):
    """Map every template leaf `t` to {"w": w_fn(k, t), "b": b_fn(k, t)} with its own key."""
    flat, treedef = jax.tree.flatten(as_template(template))
    keys = jax.random.split(key, len(flat))
    heads = [{"w": w_fn(k, t), "b": b_fn(k, t)} for k, t in zip(keys, flat, strict=True)]
    return jax.tree.unflatten(treedef, heads)


def _zeros_b(k, t):
    return jnp.zeros(t.shape, t.dtype)


# --- naive schemes --------------------------------------------------------------------------


def naive(init) -> Scheme:
    """Each head's W as one Dense layer `(dx, prod(s))` drawn by flax initialiser `init` over fan-in
    dx, b = 0 (the reference treats every head as an ordinary Linear layer). `f` is unused."""

    def scheme(key, template, f, dx):
        def w(k, t):
            n = math.prod(t.shape)
            return init(k, (dx, n), t.dtype).reshape(dx, *t.shape)

        return _heads(template, w, _zeros_b, key)

    return scheme


# --- hyperfan-in (Chang et al., 2020) -------------------------------------------------------


def hyperfan_in(var_x: float = 1.0) -> Scheme:
    """Hyperfan-in: U(-c, c) heads with c = sqrt(3 Var), b = 0.

    For layer j with fan-in d_j (a `kernel` leaf, fan-in = prod of all but its last axis) and a
    sibling `bias` leaf: Var(W_kernel) = g^2 / (2 d_j dx Var(x)), Var(W_bias) = g^2 / (2 dx Var(x)),
    so each generated pre-activation has variance g^2 (Var(input) + 1) / 2 = g^2 at unit variance:
    half from the weights, half from the bias. Without a bias the factor 2 is dropped.

    The gain g of each layer is f's: g^2 = d_j * mean(phi_kernel^2) for one draw phi ~ f (exact
    for normc and orthogonal with fan-in >= fan-out), so HFI generates weights with f's fan-in
    scaling for any base network and any f. Layers are the template's top-level entries, each
    {"kernel": (..., out), "bias"?: (out,)}.
    """

    def scheme(key, template, f, dx):
        template = as_template(template)
        key_phi, key = jax.random.split(key)
        phi = f(key_phi, template)
        heads = {}
        for k, (name, layer) in zip(jax.random.split(key, len(template)), template.items(), strict=True):
            fan_in = math.prod(layer["kernel"].shape[:-1])
            gain2 = fan_in * jnp.mean(jnp.square(phi[name]["kernel"]))
            share = 2.0 if "bias" in layer else 1.0
            var = {"kernel": gain2 / (share * fan_in * dx * var_x), "bias": gain2 / (2.0 * dx * var_x)}

            def w(kk, t, v):
                c = jnp.sqrt(3.0 * v)
                return jax.random.uniform(kk, (dx, *t.shape), t.dtype, -1.0, 1.0) * c

            keys = jax.random.split(k, len(layer))
            heads[name] = {leaf: {"w": w(kk, t, var[leaf]), "b": _zeros_b(kk, t)}
                           for kk, (leaf, t) in zip(keys, layer.items(), strict=True)}
        return heads

    return scheme


# --- HyperInit (Beck et al., 2022) ----------------------------------------------------------


def weight_hyperinit(scale: float = 1.0) -> Scheme:
    """W_l[i] = scale * phi_l^i for independent draws phi^i ~ f(split(key, dx)[i]), b = 0:
    a one-hot x = 1_i generates exactly (scale times) the i-th draw of f."""

    def scheme(key, template, f, dx):
        template = as_template(template)
        # lax.map, not vmap: draw i equals f(keys[i]) for every PRNG implementation (rbg is not
        # vmap-invariant)
        draws = jax.lax.map(lambda k: f(k, template), jax.random.split(key, dx))  # leaves (dx, *s)
        return jax.tree.map(lambda d: {"w": scale * d, "b": jnp.zeros(d.shape[1:], d.dtype)}, draws)

    return scheme


def bias_hyperinit(scale: float = 1.0) -> Scheme:
    """W = 0, b = scale * phi for one draw phi ~ f(key): every x generates the same phi, distributed
    exactly as f (f's biases, 0 under normc, become the generated biases)."""

    def scheme(key, template, f, dx):
        phi = f(key, as_template(template))
        return jax.tree.map(lambda p: {"w": jnp.zeros((dx, *p.shape), p.dtype), "b": scale * p}, phi)

    return scheme


def sum_schemes(*schemes: Scheme) -> Scheme:
    """Heads of several schemes added leaf by leaf, each with its own key."""

    def scheme(key, template, f, dx):
        keys = jax.random.split(key, len(schemes))
        outs = [s(k, template, f, dx) for s, k in zip(schemes, keys, strict=True)]
        return jax.tree.map(lambda *xs: sum(xs[1:], xs[0]), *outs)

    return scheme


def weight_bias_hyperinit() -> Scheme:
    return sum_schemes(weight_hyperinit(0.5), bias_hyperinit(0.5))


# --- FiLM -----------------------------------------------------------------------------------
# FiLM's base network keeps its own kernels; the hypernetwork generates a per-unit scale and bias
# for every layer: {layer: {"scale": (out,), "bias": (out,)}} (`film_template`). FiLM schemes return
# {"base": {layer: {"kernel": (in, out)}}, "heads": heads over the FiLM template}.


def film_template(template) -> Template:
    template = as_template(template)
    return {name: {"scale": layer["bias"], "bias": layer["bias"]} for name, layer in template.items()}


def _kernels(phi):
    return {name: {"kernel": layer["kernel"]} for name, layer in phi.items()}


def film_naive(init) -> Callable:
    """Base kernels ~ f; scale and bias heads drawn by `init` over fan-in dx, b = 0 (FiLM + Normc)."""

    def scheme(key, template, f, dx):
        key_phi, key = jax.random.split(key)
        return {"base": _kernels(f(key_phi, as_template(template))),
                "heads": naive(init)(key, film_template(template), f, dx)}

    return scheme


def film_bias_hyperinit() -> Callable:
    """phi ~ f; base kernels = phi's kernels; scale heads W = 0, b = 1; bias heads W = 0, b = phi's
    biases. At init every embedding gives the base network phi exactly."""

    def scheme(key, template, f, dx):
        phi = f(key, as_template(template))
        film_phi = {name: {"scale": jnp.ones_like(layer["bias"]), "bias": layer["bias"]}
                    for name, layer in phi.items()}
        heads = bias_hyperinit()(key, film_template(template), lambda k, t: film_phi, dx)
        return {"base": _kernels(phi), "heads": heads}

    return scheme


# --- the paper's choices --------------------------------------------------------------------


def hidden_init(config: PolicyConfig) -> Callable:
    """Non-head hypernetwork layers (the optional hidden layer): normc(hidden_gain), as the reference's
    `init_` on its `hyper_layers` (tanh follows)."""
    return BASE_INITIALISERS["normc"](config.hidden_gain)


def from_config(config: PolicyConfig, head_gain: float) -> tuple[Callable, BaseInit]:
    """(scheme, f) for `config.architecture` / `config.init`; `head_gain` is this head's VariBAD gain.

    f = normc, `hidden_gain` on hidden kernels, biases 0. Its output-layer gain:
    * weight / bias / weight_bias: `config.hyper_head_gain` (sqrt 2), the paper's HyperInit heads;
    * hfi: `head_gain` (0.01 categorical, 1 Gaussian / critic), as the reference's HFI heads;
    * film: `head_gain`: FiLM's base kernels are the base network's own (the reference builds them
      with the ordinary policy initialiser).
    Naive heads (kaiming, normc, orthogonal) use gain `hidden_gain` on every head, the reference's
    `init_` (tanh gain) applied to each hypernetwork head; they do not use f.
    """
    name, g = config.init, config.hidden_gain
    if config.architecture == "film":
        f = normc_init(g, head_gain)
        if name == "normc":
            return film_naive(BASE_INITIALISERS["normc"](g)), f
        if name == "bias":
            return film_bias_hyperinit(), f
    elif config.architecture == "hypernetwork":
        if name in ("kaiming", "normc", "orthogonal"):
            return naive(BASE_INITIALISERS[name](g)), normc_init(g, head_gain)
        if name == "hfi":
            return hyperfan_in(), normc_init(g, head_gain)
        schemes = {"weight": weight_hyperinit, "bias": bias_hyperinit, "weight_bias": weight_bias_hyperinit}
        if name in schemes:
            return schemes[name](), normc_init(g, config.hyper_head_gain)
    raise ValueError(f"no hypernetwork scheme {name!r} for architecture {config.architecture!r}")
