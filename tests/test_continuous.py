"""The continuous-action training path: Gaussian log-prob and entropy, the learned log-std, the sampled
actions, and VariBAD's state decoder (Walker), through `make_train` on small MuJoCo configs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from hyperjax import experiments
from hyperjax.config import EncoderConfig, apply_overrides
from hyperjax.ppo import distributions as dist
from hyperjax.train import make_train


def test_gaussian_log_prob_and_entropy_match_scipy():
    rng = np.random.default_rng(0)
    mean, log_std = rng.normal(size=(5, 3)), rng.normal(size=3) * 0.5
    action = rng.normal(size=(5, 3)) * 2
    got = dist.log_prob(jnp.asarray(mean), jnp.asarray(log_std), jnp.asarray(action), discrete=False)
    want = stats.norm(mean, np.exp(log_std)).logpdf(action).sum(-1)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5)
    ent = dist.entropy(jnp.asarray(mean), jnp.asarray(log_std), discrete=False)
    np.testing.assert_allclose(np.asarray(ent), np.full(5, stats.norm(0, np.exp(log_std)).entropy().sum()), rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(dist.mode(jnp.asarray(mean), discrete=False)), np.float32(mean))


@pytest.fixture(scope="module")
def cheetah():
    config = apply_overrides(experiments.get("cheetah_dir_standard"),
                             ["frames=400", "num_envs=8", "num_steps=25", "updates_per_chunk=2", "base_size=XS",
                              "gru_size=16", "vae_buffer_trials=8", "init_log_std=-0.5"])
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    after, rollout = jax.jit(trainer.rollout)(state)
    final, parts = jax.jit(trainer.ppo_update)(after, rollout)  # one update's PPO epochs on that rollout
    return trainer, state, rollout, final, jax.tree.map(jnp.mean, parts)


def test_gaussian_rollout_samples_around_the_mean_with_the_learned_std(cheetah):
    trainer, state, rollout, _, _ = cheetah
    traj = rollout.traj
    log_std = np.asarray(trainer.log_std(state.params))
    np.testing.assert_array_equal(log_std, np.full(trainer.trial.action_dim, -0.5))
    x = traj.x._replace(obs=trainer.normalise_obs(state.obs_stats, traj.x.obs))
    mean, _ = trainer.act(state, state.params, x.obs, traj.latent)
    z = (np.asarray(traj.action) - np.asarray(mean)) / np.exp(log_std)  # the sample's noise, (T, E, A)
    assert abs(z.mean()) < 0.1 and abs(z.std() - 1.0) < 0.1  # N(0, 1) noise at the learned std
    want = stats.norm(np.asarray(mean), np.exp(log_std)).logpdf(np.asarray(traj.action)).sum(-1)
    np.testing.assert_allclose(np.asarray(traj.log_prob), want, rtol=1e-4, atol=1e-4)


def test_ppo_updates_the_log_std_and_reports_the_gaussian_entropy(cheetah):
    trainer, state, _, final, metrics = cheetah
    before, after = np.asarray(trainer.log_std(state.params)), np.asarray(trainer.log_std(final.params))
    assert np.all(np.isfinite(after)) and not np.array_equal(before, after)
    assert np.all(np.abs(after - before) < 0.05)  # two clipped PPO steps at lr 1e-3
    entropy_at_init = trainer.trial.action_dim * (-0.5 + 0.5 * np.log(2 * np.pi * np.e))
    assert float(metrics["entropy"]) == pytest.approx(entropy_at_init, abs=0.05)
    assert all(np.isfinite(float(metrics[k])) for k in ("policy_loss", "value_loss", "approx_kl", "grad_norm"))


@pytest.mark.slow
def test_varibad_state_decoder_trains_on_walker_trials():
    config = apply_overrides(experiments.get("walker_standard"),
                             ["frames=3200", "num_envs=8", "num_steps=200", "updates_per_chunk=2", "base_size=XS",
                              "gru_size=16", "episodes_per_trial=1", "vae_buffer_trials=8", "vae_batch_trials=4",
                              "vae_updates=2"])
    assert config.decoder == "state"
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    state, first = jax.jit(trainer.update)(state)  # the first trials complete during this rollout
    state, second = jax.jit(trainer.update)(state)
    assert float(second["vae_reconstruction"]) > 0 and np.isfinite(float(second["vae_loss"]))
    vae_state = state.encoder.vae
    batch = vae_state.buffer.records(jnp.arange(8), jnp.zeros(8, jnp.int32))  # each env's first (complete) trial
    from hyperjax.encoders.varibad import VAE

    vae = VAE(EncoderConfig.of(config), trainer.trial.obs_dim, trainer.trial.action_dim, trainer.trial.discrete)
    pred = vae.apply(vae_state.params, jnp.zeros((8, 1, config.latent_dim)), batch.obs, batch.action,
                     batch.next_obs, method=VAE.decode)
    assert pred.shape == batch.next_obs.shape  # the state decoder predicts s_{t+1}, (E, L, S)
