"""Properties of the hypernetwork initialisation schemes (SPEC section 2), as statistics.

Run with `pytest -s` to see the HFI / naive variance table and the pre-activation variances.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax.config import Config
from hyperjax.initialisers.base import (
    TANH_GAIN,
    as_template,
    base_init,
    kaiming,
    normc,
    normc_init,
    orthogonal,
)
from hyperjax.initialisers.hyperinit import (
    bias_hyperinit,
    from_config,
    hyperfan_in,
    is_head,
    naive,
    weight_bias_hyperinit,
    weight_hyperinit,
)
from hyperjax.networks.base import base_shapes
from hyperjax.networks.hypernetwork import fused_dense, generate_from_features

DX = 10
SMALL = as_template(base_shapes((16, 64, 32), 6))  # layers with fan-in 16, 64, 32
ODD = as_template(base_shapes((7, 13, 5, 9), 3))  # four layers, fan-in < fan-out in some
SQRT2 = math.sqrt(2.0)


NORMC_F = normc_init(TANH_GAIN, SQRT2)  # f under the HyperInit schemes
ORTH_F = base_init(orthogonal(1.3), orthogonal(0.7))  # another f, for composition
CASES = {"normc f, 3 layers": (SMALL, NORMC_F), "orthogonal f, 4 odd layers": (ODD, ORTH_F)}

# Each test computes everything inside one `jax.jit`: on a shared 2-core CPU compiling is the cost,
# so one compile per test instead of one per eager op, and without XLA's optimisation passes.


def kernel_norms(k):
    return jnp.linalg.norm(k, axis=0)  # one norm per output unit (column)


def key(i):
    return jax.random.key(i, impl="rbg")  # compiles faster on CPU than threefry


def embeddings(seed, n, dx=DX):
    """Unit-variance embeddings, as HFI assumes (numpy: nothing to compile)."""
    return jnp.asarray(np.random.default_rng(seed).normal(size=(n, dx)), jnp.float32)


def one_hot(i, dx=DX):
    return jnp.zeros((1, dx)).at[0, i].set(1.0)


# --- Bias-HyperInit -----------------------------------------------------------------------------


def check_f_statistics(phi, f_name):
    """normc: every output unit's weight vector has norm = gain; orthogonal: K^T K (or K K^T) = g^2 I."""
    for name, layer in phi.items():
        k = layer["kernel"]
        if f_name.startswith("normc"):
            np.testing.assert_allclose(kernel_norms(k), SQRT2 if name == "head" else TANH_GAIN, rtol=1e-5)
        else:
            g = 0.7 if name == "head" else 1.3
            gram = k.T @ k if k.shape[0] >= k.shape[1] else k @ k.T
            np.testing.assert_allclose(gram, g**2 * np.eye(gram.shape[0]), atol=1e-5)
        assert not layer["bias"].any()


def test_bias_hyperinit_same_params_for_every_embedding_and_distributed_as_f():
    e = jnp.concatenate([embeddings(2, 7), 50 * jnp.ones((1, DX)), jnp.zeros((1, DX))])

    @jax.jit
    def run(key, e):
        out = {}
        for case, (template, f) in CASES.items():
            heads = bias_hyperinit()(key, template, f, DX)
            out[case] = generate_from_features(heads, e), f(key, template)
        return out

    for case, (gen, phi) in run(key(1), e).items():
        for name, layer in gen.items():
            for leaf, g in layer.items():  # exactly phi = f(key), for every embedding
                np.testing.assert_array_equal(g, np.broadcast_to(phi[name][leaf], g.shape), err_msg=case)
        check_f_statistics(jax.tree.map(lambda g: g[0], gen), case)


# --- Weight-HyperInit ---------------------------------------------------------------------------

ONE_HOTS = (0, 4, DX - 1)


def test_weight_hyperinit_one_hot_generates_the_ith_draw_of_f():
    @jax.jit
    def run(key):
        out = {}
        for case, (template, f) in CASES.items():
            heads = weight_hyperinit()(key, template, f, DX)
            gen = generate_from_features(heads, jnp.eye(DX)[jnp.array(ONE_HOTS)])
            draws = [f(jax.random.split(key, DX)[i], template) for i in ONE_HOTS]  # the documented draws
            out[case] = heads, gen, draws
        return out

    for case, (heads, gen, draws) in run(key(3)).items():
        for j, phi_i in enumerate(draws):
            gen_i = jax.tree.map(lambda g, j=j: g[j], gen)
            for a, b in zip(jax.tree.leaves(gen_i), jax.tree.leaves(phi_i), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7, err_msg=case)
            check_f_statistics(gen_i, case)
        # independent draws: generated kernels for different one-hots are uncorrelated
        corr = np.corrcoef(np.asarray(gen["hidden_0"]["kernel"]).reshape(len(ONE_HOTS), -1))
        assert np.abs(corr[np.triu_indices(len(ONE_HOTS), 1)]).max() < 0.2, (case, corr)
        for h in jax.tree.leaves(heads, is_leaf=is_head):
            assert not h["b"].any()


def test_weight_bias_hyperinit_is_half_of_each():
    @jax.jit
    def run(key):
        heads = weight_bias_hyperinit()(key, SMALL, NORMC_F, DX)
        return generate_from_features(heads, jnp.zeros((1, DX))), generate_from_features(heads, one_hot(2))

    zero, hot = run(key(4))
    # e = 0 leaves only the Bias-HyperInit half: 0.5 * a normc draw, column norms 0.5 g
    for name, layer in zero.items():
        gain = SQRT2 if name == "head" else TANH_GAIN
        np.testing.assert_allclose(kernel_norms(layer["kernel"][0]), 0.5 * gain, rtol=1e-5)
    # one-hot: 0.5 * (phi^i + phi_shared), two independent draws: mean squared column norm 0.5 g^2
    k = hot["hidden_1"]["kernel"][0]
    np.testing.assert_allclose(np.mean(kernel_norms(k) ** 2), 0.5 * TANH_GAIN**2, rtol=0.15)


# --- naive schemes ------------------------------------------------------------------------------


def test_naive_heads_ignore_base_fan_in():
    inits = {"kaiming": kaiming(TANH_GAIN), "normc": normc(TANH_GAIN), "orthogonal": orthogonal(TANH_GAIN)}
    heads = jax.jit(lambda k: {n: naive(i)(k, ODD, NORMC_F, DX) for n, i in inits.items()})(key(5))
    for name, tree in heads.items():
        for h in jax.tree.leaves(tree, is_leaf=is_head):
            w = np.asarray(h["w"]).reshape(DX, -1)  # one column per generated parameter
            assert not h["b"].any()
            if name == "normc":  # each generated parameter's weight vector over dx has norm = gain
                np.testing.assert_allclose(kernel_norms(w), TANH_GAIN, rtol=1e-5)
            elif name == "kaiming" and w.shape[1] >= 30:  # U(-c, c), Var = gain^2 / dx
                np.testing.assert_allclose(np.var(w), TANH_GAIN**2 / DX, rtol=0.3)
            elif name == "orthogonal":  # orthonormal rows (dx < number of generated parameters)
                gram = w @ w.T if w.shape[1] >= DX else w.T @ w
                np.testing.assert_allclose(gram, TANH_GAIN**2 * np.eye(gram.shape[0]), atol=1e-4)


# --- HFI vs naive: the paper's failure mechanism, in numbers ----------------------------------

HFI_WIDTHS = (16, 256, 64)  # base fan-ins 16, 256, 64
HFI_OUT = 8
N_E = 256


LAYERS = ("hidden_0", "hidden_1", "head")


def _scheme_stats(scheme, f, template, e, x_key):
    """Var(generated kernel / bias) per layer, and base pre-activation variances for unit-variance
    inputs: `isolated` feeds each layer N(0, 1) inputs, `propagated` runs N(0, 1) through the net."""
    heads = scheme(key(6), template, f, DX)
    gen = generate_from_features(heads, e)
    phi = f(key(9), template)
    isolated, propagated = [], []
    h = jax.random.normal(x_key, (e.shape[0], HFI_WIDTHS[0]))
    for i, name in enumerate(LAYERS):
        x = jax.random.normal(jax.random.fold_in(x_key, i), (e.shape[0], template[name]["kernel"].shape[0]))
        isolated.append(jnp.var(fused_dense(x, e, heads[name]["kernel"], heads[name]["bias"])))
        pre = fused_dense(h, e, heads[name]["kernel"], heads[name]["bias"])
        propagated.append(jnp.var(pre))
        h = jnp.tanh(pre)
    return {"var_w": [jnp.mean(jnp.square(gen[n]["kernel"])) for n in LAYERS],
            "var_b": [jnp.mean(jnp.square(gen[n]["bias"])) for n in LAYERS],
            "isolated": isolated, "propagated": propagated,
            "f_var_w": [jnp.mean(jnp.square(phi[n]["kernel"])) for n in LAYERS]}


def _variance_table():
    template = as_template(base_shapes(HFI_WIDTHS, HFI_OUT))
    e = embeddings(7, N_E)
    schemes = {}
    for init in ("kaiming", "normc", "orthogonal", "hfi", "bias", "weight", "weight_bias", "f"):
        if init == "f":  # the base network's own initialiser (what Bias-HyperInit with head gain 1 gives)
            schemes[init] = bias_hyperinit(), normc_init(TANH_GAIN, 1.0)
        else:
            schemes[init] = from_config(Config(architecture="hypernetwork", init=init), head_gain=1.0)
    run = jax.jit(lambda e, k: {n: _scheme_stats(s, f, template, e, k) for n, (s, f) in schemes.items()})
    return jax.tree.map(float, run(e, key(8)))


@pytest.fixture(scope="module")
def table():
    rows = _variance_table()
    fan_ins = [HFI_WIDTHS[0], HFI_WIDTHS[1], HFI_WIDTHS[2]]
    print(f"\nGenerated-parameter and pre-activation variances, e ~ N(0, I_{DX}) ({N_E} samples), "
          f"base fan-ins {fan_ins}, f = normc (hidden gain 5/3, head gain 1; sqrt 2 under HyperInit), "
          "naive heads gain 5/3")
    print(f"{'scheme':12s} {'Var(W_gen) per layer':36s} {'d_j * Var(W_gen)':28s} {'Var(b_gen)':26s} "
          f"{'pre-act var, unit input':28s} {'pre-act var, propagated':28s}")
    for name, r in rows.items():
        fmt = lambda v: " ".join(f"{x:8.3g}" for x in v)
        scaled = [d * v for d, v in zip(fan_ins, r["var_w"], strict=True)]
        print(f"{name:12s} {fmt(r['var_w']):36s} {fmt(scaled):28s} "
              f"{fmt(r['var_b']):26s} {fmt(r['isolated']):28s} {fmt(r['propagated']):28s}")
    return rows


def test_hfi_weight_variance_scales_as_one_over_base_fan_in(table):
    gains2 = [TANH_GAIN**2, TANH_GAIN**2, 1.0]
    hfi = table["hfi"]
    for d_j, g2, var_w, var_b in zip(HFI_WIDTHS, gains2, hfi["var_w"], hfi["var_b"], strict=True):
        np.testing.assert_allclose(var_w, g2 / (2 * d_j), rtol=0.12)  # Var = g^2 / (2 d_j), dx Var(e) cancels
        np.testing.assert_allclose(var_b, g2 / 2, rtol=0.25)
    # the fan-in ratio of layers 0 (16) and 1 (256) appears in HFI's variances, not in the naive ones
    hfi, kai, nrm = table["hfi"]["var_w"], table["kaiming"]["var_w"], table["normc"]["var_w"]
    np.testing.assert_allclose(hfi[0] / hfi[1], 256 / 16, rtol=0.15)
    for naive_var in (kai, nrm):
        np.testing.assert_allclose(naive_var, TANH_GAIN**2, rtol=0.12)  # independent of the base fan-in
        np.testing.assert_allclose(naive_var[0] / naive_var[1], 1.0, rtol=0.15)


def test_naive_weights_too_large_by_the_fan_in(table):
    f_var = table["f"]["var_w"]
    np.testing.assert_allclose(f_var, table["f"]["f_var_w"], rtol=1e-5)
    for scheme in ("kaiming", "normc"):
        ratio = np.array(table[scheme]["var_w"]) / np.array(f_var)
        # ratio = d_j * (gain_naive / gain_f)^2: fan-in for hidden layers, fan-in * 25/9 for the head
        np.testing.assert_allclose(ratio, np.array(HFI_WIDTHS) * [1, 1, TANH_GAIN**2], rtol=0.15)


def test_pre_activation_variance_per_layer(table):
    gains2 = np.array([TANH_GAIN**2, TANH_GAIN**2, 1.0])
    # HFI and f keep Var(pre-activation) = g^2 Var(input) layer by layer (unit-variance input)
    np.testing.assert_allclose(table["hfi"]["isolated"], gains2, rtol=0.15)
    np.testing.assert_allclose(table["f"]["isolated"], gains2, rtol=0.15)
    # naive heads: g^2 (d_j + 1), too large by about the base fan-in
    for scheme in ("kaiming", "normc"):
        expected = TANH_GAIN**2 * (np.array(HFI_WIDTHS) + 1)
        np.testing.assert_allclose(table[scheme]["isolated"], expected, rtol=0.2)
    # propagated through tanh: HFI stays within a factor 2 of f in every layer; naive Kaiming's head
    # pre-activations are ~fan-in times larger
    ratio = np.array(table["hfi"]["propagated"]) / np.array(table["f"]["propagated"])
    assert np.all((ratio > 0.5) & (ratio < 2)), ratio
    assert table["kaiming"]["propagated"][2] > 10 * table["f"]["propagated"][2]


def test_hfi_composes_with_any_f_and_shapes():
    """HFI reads its gains from f: generated weight variance = half of f's weight variance, per
    layer, for any f and any base shapes; the bias heads carry the other half of the layer's gain."""
    fs = {"orthogonal": ORTH_F, "kaiming": base_init(kaiming(2.0), kaiming(0.5))}

    @jax.jit
    def run(k, e):
        out = {}
        for name, f in fs.items():
            heads = hyperfan_in()(k, ODD, f, DX)
            phi = f(jax.random.split(k)[0], ODD)  # the draw HFI measured its gains on
            out[name] = heads, generate_from_features(heads, e), phi
        return out

    for case, (heads, gen, phi) in run(key(10), embeddings(11, 2048)).items():
        for name in ODD:
            f_var = float(np.mean(np.square(phi[name]["kernel"])))
            fan_in = ODD[name]["kernel"].shape[0]
            var_w = np.mean(np.square(gen[name]["kernel"]))
            np.testing.assert_allclose(var_w, f_var / 2, rtol=0.12, err_msg=case)
            # bias head: Var(W) = g^2 / (2 dx), g^2 = fan_in * f_var; few entries: a 4-sigma tolerance
            w = np.asarray(heads[name]["bias"]["w"])
            np.testing.assert_allclose(np.var(w), fan_in * f_var / (2 * DX), rtol=4 * math.sqrt(0.8 / w.size),
                                       err_msg=case)
