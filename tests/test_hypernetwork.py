"""The hypernetwork: fused apply = per-sample weights, the actor-critic for every scheme, counts."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax.config import SCHEMES, Config, PolicyConfig
from hyperjax.initialisers.base import as_template, kaiming
from hyperjax.initialisers.hyperinit import naive
from hyperjax.networks.base import base_apply, base_shapes
from hyperjax.networks.counts import parameter_counts
from hyperjax.networks.hypernetwork import (
    HyperBase,
    fused_apply,
    fused_dense,
    generate,
    init_theta,
    materialised_apply,
)
from hyperjax.networks.policy import ActorCritic

WIDTHS = (24, 20, 12)
DZ = 10
B = 7
NAIVE = naive(kaiming(1.0))


def random_theta(seed, out_dim, hidden):
    """theta with every leaf random and nonzero (numpy: no compile), so every term of the fused
    layer is exercised: {"heads": ..., "hidden"?: ...} with the shapes `init_theta` gives."""
    rng = np.random.default_rng(seed)
    shapes = jax.eval_shape(lambda k: init_theta(k, base_shapes(WIDTHS, out_dim), NAIVE, None, DZ, hidden,
                                                 kaiming(1.0)), jax.random.key(0))
    return jax.tree.map(lambda t: jnp.asarray(rng.normal(size=t.shape) / np.sqrt(t.shape[0]), jnp.float32),
                        shapes)


def inputs(seed, lead=(B,)):
    rng = np.random.default_rng(seed)
    return (jnp.asarray(rng.normal(size=(*lead, WIDTHS[0])), jnp.float32),
            jnp.asarray(np.tanh(rng.normal(size=(*lead, DZ))), jnp.float32))


def test_fused_dense_equals_materialised_layer():
    """Each layer type: hidden (24 -> 20), actor head (12 -> 6), critic head (12 -> 1); dx 10 and 16."""
    rng = np.random.default_rng(0)
    normal = lambda *shape: jnp.asarray(rng.normal(size=shape), jnp.float32)
    cases = []
    for i, o in ((24, 20), (12, 6), (12, 1)):
        for dx in (10, 16):
            cases.append((normal(B, i), normal(B, dx), {"w": normal(dx, i, o), "b": normal(i, o)},
                          {"w": normal(dx, o), "b": normal(o)}))

    @jax.jit
    def run(cases):
        out = []
        for x, z, kh, bh in cases:
            kernel = jnp.tensordot(z, kh["w"], axes=1) + kh["b"]  # (B, i, o), per-sample weights
            bias = z @ bh["w"] + bh["b"]
            out.append((jnp.einsum("bi,bio->bo", x, kernel) + bias,
                        *[fused_dense(x, z, kh, bh, order) for order in ("slices", "outer")]))
        return out

    for materialised, *fused in run(cases):
        assert np.abs(materialised).max() > 1.0  # not a trivially-zero comparison
        for y in fused:
            np.testing.assert_allclose(y, materialised, rtol=1e-4, atol=1e-4)


def test_fused_apply_equals_vmap_over_base_pytree():
    """Actor (6) and critic (1) heads, linear and two-layer hypernetworks: the fused network equals
    `jax.vmap(base_apply)` over the generated per-sample pytree; so does the module, either path."""

    x, e = inputs(1)
    thetas = {(o, h): random_theta(10 * o + h, o, h) for o, h in ((6, 0), (6, 16), (1, 0), (1, 16))}

    @jax.jit
    def run(thetas):
        out = {}
        for (out_dim, hidden), theta in thetas.items():
            per_sample = jax.vmap(base_apply)(generate(theta, e), x)  # the canonical base network
            modules = [HyperBase(WIDTHS, out_dim, DZ, NAIVE, None, hidden=hidden, fused=fused)
                       for fused in (True, False)]
            out[out_dim, hidden] = (fused_apply(theta, x, e), per_sample,
                                    *[m.apply({"params": theta}, x, e) for m in modules])
        return out

    for case, (fused, per_sample, mod_fused, mod_materialised) in run(thetas).items():
        assert fused.shape == (B, case[0])
        assert np.std(np.asarray(per_sample)) > 0.5
        for y in (fused, mod_fused, mod_materialised):
            np.testing.assert_allclose(y, per_sample, rtol=1e-4, atol=1e-4, err_msg=str(case))


def test_fused_path_never_forms_per_sample_weights():
    """No (B, in, out) array anywhere in the fused forward + backward (jaxpr and compiled HLO); the
    materialised path, for contrast, has them."""
    theta = random_theta(5, 6, 0)
    x, e = inputs(6)
    per_sample = [f"{B},{i},{o}" for i, o in ((24, 20), (20, 12), (12, 6))]
    slices, outer = (functools.partial(fused_apply, order=order) for order in ("slices", "outer"))
    for apply, expect in ((slices, False), (outer, False), (materialised_apply, True)):
        grad = jax.jit(jax.grad(lambda t, x, e, apply=apply: jnp.sum(apply(t, x, e) ** 2), argnums=(0, 1, 2)))
        jaxpr = str(jax.make_jaxpr(grad)(theta, x, e))
        hlo = grad.lower(theta, x, e).compile().as_text()
        for shape in per_sample:
            assert (f"[{shape}]" in jaxpr) == expect, (apply, shape)
            assert (f"[{shape}]" in hlo) == expect, (apply, shape)


def test_generate_mirrors_the_base_pytree_and_module_handles_leading_axes():
    theta = random_theta(2, 6, 0)
    x, e = inputs(3, lead=(3, 4))

    @jax.jit
    def run(x, e):
        module = HyperBase(WIDTHS, 6, DZ, NAIVE, None)
        flat = fused_apply(theta, x.reshape(12, -1), e.reshape(12, -1))
        return generate(theta, e), module.apply({"params": theta}, x, e), flat

    gen, y, flat = run(x, e)
    expected = jax.tree.map(lambda t: (3, 4, *t.shape), as_template(base_shapes(WIDTHS, 6)))
    assert jax.tree.map(jnp.shape, gen) == expected
    assert y.shape == (3, 4, 6)
    np.testing.assert_allclose(y.reshape(12, 6), flat, rtol=1e-6, atol=1e-6)


# --- the full actor-critic ----------------------------------------------------------------------

COMBOS = [(arch, init, {}) for arch, inits in SCHEMES.items() for init in inits] + [
    ("hypernetwork", "bias", {"hyper_hidden": 16, "fused": False}),  # two-layer, materialised apply
]


def test_actor_critic_initialises_and_runs_for_every_architecture_and_scheme():
    obs_dim, latent_dim, actions = 5, 10, 4
    rng = np.random.default_rng(4)
    obs = jnp.asarray(rng.normal(size=(B, obs_dim)), jnp.float32)
    latents = jnp.asarray(rng.normal(size=(2, B, latent_dim)), jnp.float32)

    # one small jitted init per combination (cheaper to compile than one large program), eager
    # applies (their primitives compile once and are shared by all combinations); the rbg PRNG
    # compiles faster than threefry on CPU, and the properties do not depend on the PRNG
    key = jax.random.key(6, impl="rbg")
    for i, (arch, init, extra) in enumerate(COMBOS):
        cfg = Config(architecture=arch, init=init, base_size="XS", **extra).validate()
        model = ActorCritic(PolicyConfig.of(cfg), actions, discrete=i % 2 == 0)
        params = jax.jit(model.init)(jax.random.fold_in(key, i), obs, latents[0])
        results = [model.apply(params, obs, lat) for lat in latents]
        for actor_out, value in results:
            assert actor_out.shape == (B, actions) and value.shape == (B,), (arch, init)
            assert np.isfinite(actor_out).all() and np.isfinite(value).all(), (arch, init)
        (a0, v0), (a1, v1) = results
        if init == "bias":  # Bias-HyperInit: at init the policy ignores the embedding entirely
            np.testing.assert_array_equal(a0, a1, err_msg=f"{arch} {extra}")
            np.testing.assert_array_equal(v0, v1, err_msg=f"{arch} {extra}")
        else:
            assert not np.allclose(v0, v1), (arch, init, extra)


# --- parameter counts ---------------------------------------------------------------------------


def test_parameter_counts_xl_six_actions():
    hyper = parameter_counts(Config(architecture="hypernetwork", init="bias", base_size="XL"), 20, 6)
    assert hyper["base_actor"] == hyper["generated_actor"] == 99_462
    assert 99_462 == 256 * 256 + 256 + 256 * 128 + 128 + 128 * 6 + 6
    assert hyper["base_critic"] == 98_817
    # linear hypernetwork from a 10-d embedding: (10 + 1) weights per generated parameter, ~2.18 M
    assert hyper["hypernetwork"] == 11 * (99_462 + 98_817) == 2_181_069
    assert hyper["learned_base"] == 0

    two_layer = parameter_counts(Config(architecture="hypernetwork", init="hfi", base_size="XL",
                                        hyper_hidden=32), 20, 6)
    assert two_layer["hypernetwork"] == 2 * (10 * 32 + 32) + 33 * (99_462 + 98_817)

    std = parameter_counts(Config(architecture="standard", base_size="XL"), 20, 6)
    assert std["hypernetwork"] == 0 and std["learned_base"] == std["base"]
    assert std["base_actor"] == 99_462 + 10 * 256  # e concatenated to the state embedding
    assert std["total"] == std["base"] + std["encoders"] + std["other"]
    # state encoder 20 -> 256, latent encoder (2 * latent_dim = 10) -> 10
    assert std["encoders"] == hyper["encoders"] == (20 * 256 + 256) + (10 * 10 + 10)

    film = parameter_counts(Config(architecture="film", init="bias", base_size="XL"), 20, 6, discrete=True)
    assert film["base_actor"] == 99_462 and film["generated_actor"] == 2 * (256 + 128 + 6)
    assert film["learned_base"] == (99_462 - 256 - 128 - 6) + (98_817 - 256 - 128 - 1)
    assert film["hypernetwork"] == 11 * 2 * ((256 + 128 + 6) + (256 + 128 + 1))
    assert film["other"] == 0  # categorical: no log-std
