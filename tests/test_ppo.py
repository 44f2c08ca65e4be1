"""PPO pieces against plain numpy references."""

import jax.numpy as jnp
import numpy as np

from hyperjax.ppo.gae import gae
from hyperjax.ppo.normalisation import init_stats, update_stats


def gae_numpy(r, v, d, last_v, gamma, lam):
    T, B = r.shape
    adv = np.zeros((T, B))
    next_adv, next_v = np.zeros(B), last_v
    for t in reversed(range(T)):
        nd = 1.0 - d[t]
        delta = r[t] + gamma * next_v * nd - v[t]
        next_adv = delta + gamma * lam * nd * next_adv
        adv[t] = next_adv
        next_v = v[t]
    return adv, adv + v


def test_gae_matches_numpy_reference():
    rng = np.random.default_rng(0)
    T, B = 37, 5
    r, v = rng.normal(size=(T, B)), rng.normal(size=(T, B))
    d = rng.random((T, B)) < 0.1
    last_v = rng.normal(size=B)
    adv, ret = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.asarray(last_v), 0.95, 0.9)
    adv_np, ret_np = gae_numpy(r, v, d.astype(float), last_v, 0.95, 0.9)
    np.testing.assert_allclose(adv, adv_np, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ret_np, rtol=1e-5, atol=1e-5)


def test_gae_does_not_bootstrap_across_trial_end():
    r = jnp.array([[1.0], [0.0]])
    v = jnp.array([[0.0], [100.0]])
    adv, _ = gae(r, v, jnp.array([[True], [False]]), jnp.array([0.0]), 0.9, 1.0)
    assert float(adv[0, 0]) == 1.0  # V(s_1) = 100 belongs to the next trial


def test_running_stats_match_numpy_over_batches():
    rng = np.random.default_rng(1)
    data = rng.normal(3.0, 2.0, size=(1000, 4))
    stats = init_stats((4,))
    for batch in np.split(data, 10):
        stats = update_stats(stats, jnp.asarray(batch))
    np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-3)
    np.testing.assert_allclose(stats.var, data.var(0), rtol=1e-3)


def _value_loss_numpy(new_v, old_v, ret, clip, kind):
    def huber(x):  # torch's smooth L1 with beta 1
        return np.where(np.abs(x) < 1, 0.5 * x ** 2, np.abs(x) - 0.5)
    loss = huber if kind == "huber" else np.square
    v_clipped = old_v + np.clip(new_v - old_v, -clip, clip)
    return 0.5 * np.maximum(loss(new_v - ret), loss(v_clipped - ret)).mean()


def test_clipped_value_loss_mse_and_huber_match_numpy():
    from hyperjax.ppo.loss import ppo_loss

    rng = np.random.default_rng(2)
    shape = (40, 3)
    new_v, old_v = rng.normal(size=shape), rng.normal(size=shape)
    ret = rng.normal(scale=3.0, size=shape)  # errors on both sides of the Huber kink
    zeros = jnp.zeros(shape)
    got = {}
    for kind in ("mse", "huber"):
        _, parts = ppo_loss(zeros, zeros, jnp.asarray(rng.normal(size=shape)), jnp.asarray(new_v), jnp.asarray(old_v),
                            jnp.asarray(ret), zeros, clip_eps=0.1, value_coef=0.5, entropy_coef=0.0, value_loss=kind)
        got[kind] = float(parts["value_loss"])
        np.testing.assert_allclose(got[kind], _value_loss_numpy(new_v, old_v, ret, 0.1, kind), rtol=1e-5)
    assert got["huber"] < got["mse"]  # large errors count linearly


def test_value_loss_choice_is_validated():
    import pytest

    from hyperjax.config import Config, ConfigError

    with pytest.raises(ConfigError, match="value_loss"):
        Config(value_loss="l1").validate()
