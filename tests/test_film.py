"""FiLM: Bias-HyperInit gives scales 1 and f's weights for every embedding; the FiLM layer is the
base network with per-sample weights kernel * scale and bias."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax.config import Config, PolicyConfig
from hyperjax.initialisers.base import TANH_GAIN, normc_init
from hyperjax.initialisers.hyperinit import film_bias_hyperinit, from_config, is_head
from hyperjax.networks.base import base_apply, base_shapes
from hyperjax.networks.film import FiLMBase, film_apply, film_generate, film_modulation

WIDTHS = (24, 20, 12)
DZ = 10
B = 9
HEAD_GAIN = 0.01  # categorical actor


def key(i):
    return jax.random.key(i, impl="rbg")  # compiles faster on CPU than threefry


def inputs(seed, n=B):
    rng = np.random.default_rng(seed)
    return (jnp.asarray(rng.normal(size=(n, WIDTHS[0])), jnp.float32),
            jnp.asarray(np.tanh(3 * rng.normal(size=(n, DZ))), jnp.float32))


def film(init, out_dim=6, hidden=0):
    cfg = Config(architecture="film", init=init, base_size="XS", hyper_hidden=hidden)
    return FiLMBase.from_config(PolicyConfig.of(cfg), WIDTHS, out_dim, HEAD_GAIN)


def test_film_bias_hyperinit_scales_one_and_base_weights_a_draw_of_f():
    x, e = inputs(0)
    f = normc_init(TANH_GAIN, HEAD_GAIN)  # FiLM's f: the base network's own normc

    @jax.jit
    def run(k):
        out = {}
        for hidden in (0, 16):
            module = film("bias", hidden=hidden)
            params = module.init(k, x, e)["params"]
            out[hidden] = (params, film_modulation(params, e), module.apply({"params": params}, x, e),
                           module.apply({"params": params}, e, method="generate"))
        draw = film_bias_hyperinit()(k, base_shapes(WIDTHS, 6), f, DZ)
        return out, draw, f(k, base_shapes(WIDTHS, 6))

    out, draw, phi = run(key(1))
    # the scheme's contract: base kernels = phi's kernels for phi = f(key)
    for name in phi:
        np.testing.assert_array_equal(draw["base"][name]["kernel"], phi[name]["kernel"])
    for hidden, (params, mod, y, generated) in out.items():
        for name, m in mod.items():
            np.testing.assert_array_equal(m["scale"], 1.0)  # every embedding, every unit
            np.testing.assert_array_equal(m["bias"], 0.0)  # phi's biases (0 under normc)
            norms = np.linalg.norm(params["base"][name]["kernel"], axis=0)
            np.testing.assert_allclose(norms, HEAD_GAIN if name == "head" else TANH_GAIN, rtol=1e-5)
        # hence the FiLM network is the base network with phi = (kernels, 0), whatever e is
        base = {n: {"kernel": layer["kernel"], "bias": jnp.zeros(layer["kernel"].shape[1])}
                for n, layer in params["base"].items()}
        np.testing.assert_allclose(y, base_apply(base, x), rtol=1e-5, atol=1e-7)
        for name in base:
            np.testing.assert_allclose(generated[name]["kernel"],
                                       np.broadcast_to(base[name]["kernel"], generated[name]["kernel"].shape))
        heads = jax.tree.leaves(params["heads"], is_leaf=is_head)
        assert all(not h["w"].any() for h in heads), hidden


def test_film_normc_heads():
    x, e = inputs(1)
    module = film("normc")
    params = jax.jit(module.init)(key(2), x, e)["params"]
    for name, layer in params["heads"].items():
        for head in layer.values():  # scale and bias heads: normc over dx (gain 5/3), b = 0
            np.testing.assert_allclose(np.linalg.norm(head["w"], axis=0), TANH_GAIN, rtol=1e-5)
            assert not head["b"].any()
        np.testing.assert_allclose(np.linalg.norm(params["base"][name]["kernel"], axis=0),
                                   HEAD_GAIN if name == "head" else TANH_GAIN, rtol=1e-5)
    scales = film_modulation(params, e)["hidden_0"]["scale"]
    assert np.std(np.asarray(scales)) > 0.3  # the embedding modulates every unit


def test_film_apply_equals_vmap_over_the_equivalent_base_pytree():
    """Actor and critic heads, linear and two-layer hypernetworks, random (non-init) parameters."""
    x, e = inputs(2)
    rng = np.random.default_rng(3)
    thetas = {}
    for out_dim in (6, 1):
        for hidden in (0, 16):
            shapes = jax.eval_shape(film("normc", out_dim, hidden).init, key(0), x, e)["params"]
            thetas[out_dim, hidden] = jax.tree.map(
                lambda t: jnp.asarray(rng.normal(size=t.shape) / np.sqrt(t.shape[0]), jnp.float32), shapes)

    @jax.jit
    def run(thetas):
        return {case: (film_apply(t, x, e), jax.vmap(base_apply)(film_generate(t, e), x))
                for case, t in thetas.items()}

    for case, (y, per_sample) in run(thetas).items():
        assert y.shape == (B, case[0])
        assert np.std(np.asarray(per_sample)) > 0.05
        np.testing.assert_allclose(y, per_sample, rtol=1e-4, atol=1e-5, err_msg=str(case))


def test_hfi_is_not_defined_for_film():
    with pytest.raises(ValueError):
        from_config(Config(architecture="film", init="hfi"), 1.0)
