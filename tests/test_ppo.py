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


def test_approx_kl_estimates_the_gaussian_kl_and_reads_inf_on_overflow():
    """`approx_kl` is the k3 estimator (r - 1) - log r over samples of the rollout's policy: its mean is
    KL(old || new), which for unit Gaussians shifted by mu is mu^2 / 2. A ratio past float32's range
    gives inf (it used to give NaN, inf - inf)."""
    from hyperjax.ppo.loss import ppo_loss

    rng = np.random.default_rng(3)
    a = rng.normal(size=400_000)  # actions drawn from the old policy N(0, 1)
    for mu in (0.1, 0.5):
        old_logp, new_logp = -0.5 * a**2, -0.5 * (a - mu) ** 2  # the shared normaliser cancels in the ratio
        z = jnp.zeros(a.shape)
        _, parts = ppo_loss(jnp.asarray(new_logp), jnp.asarray(old_logp), z, z, z, z, z,
                            clip_eps=0.2, value_coef=0.5, entropy_coef=0.0)
        np.testing.assert_allclose(float(parts["approx_kl"]), mu**2 / 2, rtol=0.03)
    _, parts = ppo_loss(jnp.asarray([100.0]), jnp.zeros(1), *(jnp.zeros(1),) * 5, clip_eps=0.2, value_coef=0.5,
                        entropy_coef=0.0)
    assert float(parts["approx_kl"]) == np.inf  # an overflowing ratio reads as an infinite KL, not NaN


def test_value_loss_choice_is_validated():
    import pytest

    from hyperjax.config import Config, ConfigError

    with pytest.raises(ConfigError, match="value_loss"):
        Config(value_loss="l1").validate()


def test_accumulated_minibatch_gradient_equals_one_pass():
    """`ppo_pass_samples` only bounds memory: a minibatch's gradient accumulated over 4 passes equals the
    one-pass gradient (VariBAD's stored latents, and RL2's GRU re-unrolled per env slice). (Compared
    before Adam: Adam is scale-invariant, so a sum instead of a mean would not show after it.)"""
    import jax
    import pytest

    from hyperjax.config import Config
    from hyperjax.ppo.loss import normalise_advantages
    from hyperjax.train import make_train

    for encoder in ("varibad", "rl2"):
        one = Config(env="grid_world", encoder=encoder, architecture="hypernetwork", init="bias", num_envs=8,
                     num_steps=20, gru_size=8, base_size="XS", num_minibatches=1, frames=160)
        four = one.replace(ppo_pass_samples=40)
        assert (one.accumulation_passes, four.accumulation_passes) == (1, 4)
        t1, t4 = make_train(one), make_train(four)
        state = jax.jit(t1.init)(jax.random.PRNGKey(0))
        _, rollout = jax.jit(t1.rollout)(state)
        traj, last_value = rollout.traj, rollout.last_value
        adv, ret = gae(traj.reward, traj.value, traj.done, last_value, one.gamma, one.gae_lambda)
        batch = (traj, normalise_advantages(adv), ret)
        (l1, p1), g1 = jax.jit(t1.minibatch_gradient)(state.params, state, batch)
        (l4, p4), g4 = jax.jit(t4.minibatch_gradient)(state.params, state, batch)
        assert float(l4) == pytest.approx(float(l1), rel=1e-5, abs=1e-7)
        for k in p1:
            assert float(p4[k]) == pytest.approx(float(p1[k]), rel=1e-5, abs=1e-7), k
        scale = max(float(np.abs(np.asarray(g)).max()) for g in jax.tree.leaves(g1))
        for a, b in zip(jax.tree.leaves(g1), jax.tree.leaves(g4), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-5 * scale)
