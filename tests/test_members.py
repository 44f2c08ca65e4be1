"""Members over initialisation schemes: schemes that share one parameter layout train in one vmapped program,
and each member is the run of its (scheme, seed) alone."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax.config import Config, ConfigError
from hyperjax.train import make_train

CFG = Config(env="grid_world", encoder="varibad", architecture="hypernetwork", init="bias", base_size="XS",
             gru_size=16, latent_dim=3, num_envs=8, num_steps=30, num_minibatches=2, frames=8 * 30 * 3,
             updates_per_chunk=3, vae_buffer_trials=16, vae_batch_trials=4, lr=1e-3)
SCHEMES = ("kaiming", "bias")
# a member against its run alone after a chunk of updates, at float32 tolerances: XLA's optimised programs (the
# unoptimised ones round differently enough to drift past them)
pytestmark = pytest.mark.usefixtures("optimised_compile")


def test_a_member_of_a_multi_scheme_program_is_its_scheme_and_seed_alone():
    together = make_train(CFG, inits=SCHEMES)
    keys = jnp.stack([jax.random.PRNGKey(3)] * len(SCHEMES))
    schemes = jnp.arange(len(SCHEMES))
    lrs = jnp.full(len(SCHEMES), CFG.lr)
    init = jax.jit(jax.vmap(together.init))(keys, lrs, schemes)
    states, metrics = jax.jit(jax.vmap(together.run_chunk))(init)
    for i, scheme in enumerate(SCHEMES):
        alone = make_train(CFG.replace(init=scheme))
        first = jax.jit(alone.init)(jax.random.PRNGKey(3))
        for a, b in zip(jax.tree.leaves(first.params), jax.tree.leaves(init.params), strict=True):
            # the same draw; vmapped, its float32 arithmetic may round differently (as vmapped seeds do)
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[i], rtol=1e-5, atol=1e-7)
        state, m = jax.jit(alone.run_chunk)(first)
        for a, b in zip(jax.tree.leaves(state.params), jax.tree.leaves(states.params), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[i], rtol=1e-4, atol=1e-6)
        assert float(m["value_loss"]) == pytest.approx(float(metrics["value_loss"][i]), rel=1e-4)
    # the schemes did draw different parameters
    assert any(not np.allclose(np.asarray(x)[0], np.asarray(x)[1]) for x in jax.tree.leaves(init.params))


def test_schemes_must_exist_for_the_architecture_and_not_repeat():
    with pytest.raises(ConfigError, match="film_bias"):
        make_train(CFG, inits=("bias", "film_bias"))
    with pytest.raises(ConfigError, match="repeat"):
        make_train(CFG, inits=("bias", "bias"))


def test_one_scheme_is_the_scheme_drawn_and_the_one_recorded(tmp_path):
    """`--inits hfi` alone trains HFI (not the config's own `init`), and config.json says so."""
    import json

    from hyperjax.runner import run

    key = jax.random.PRNGKey(0)
    drawn = jax.jit(make_train(CFG, inits=("hfi",)).init)(key).params
    hfi = jax.jit(make_train(CFG.replace(init="hfi")).init)(key).params
    bias = jax.jit(make_train(CFG).init)(key).params
    for a, b in zip(jax.tree.leaves(drawn), jax.tree.leaves(hfi), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert any(not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(drawn), jax.tree.leaves(bias), strict=True))
    run("grid_bias", CFG.replace(frames=8 * 30), 1, tmp_path / "run", progress=False, inits=["hfi"])
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert (saved["init"], saved["inits"]) == ("hfi", ["hfi"])

