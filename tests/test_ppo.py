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
