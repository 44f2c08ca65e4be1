"""The reference's protocol: the evaluation metric, whole-batch advantage normalisation, VecNormalize's
running return, and PyTorch's default initialisation of the embedding layers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax.config import Config
from hyperjax.ppo.normalisation import discounted_return, init_stats, update_stats
from hyperjax.train import EVAL_STREAM, make_train

GRID = Config(env="grid_world", encoder="rl2", architecture="standard", base_size="XS", gru_size=8, num_envs=8,
              num_steps=30, num_minibatches=2, frames=8 * 30 * 4, updates_per_chunk=2, eval_tasks=12)


# --- evaluation --------------------------------------------------------------------------------


def test_greedy_evaluation_of_a_fixed_policy_equals_the_hand_computed_trial_return():
    trainer = make_train(GRID)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    head = state.params["params"]["policy"]["actor"]["head"]
    up = {"kernel": jnp.zeros_like(head["kernel"]), "bias": jnp.zeros_like(head["bias"]).at[1].set(1.0)}
    params = jax.tree.map(lambda x: x, state.params)
    params["params"]["policy"]["actor"]["head"] = up  # argmax is always "up", whatever the input
    state = state._replace(params=params)
    returns = np.asarray(jax.jit(trainer.evaluate)(state)["return"])

    k_reset, _ = jax.random.split(jax.random.fold_in(state.key, EVAL_STREAM))
    goals = np.asarray(trainer.reset_envs(k_reset, GRID.eval_tasks).trial_state.task.goal)
    # moving up from (0, 0): after step k of an episode the agent is at (0, min(k, 4)); 4 episodes of 15 steps
    y = np.minimum(np.arange(1, 16), 4)
    expected = [4 * np.sum(np.where((gx == 0) & (y == gy), 1.0, -0.1)) for gx, gy in goals]
    assert len(set(map(tuple, goals))) > 3  # several goals were drawn
    np.testing.assert_allclose(returns, expected, rtol=1e-5)
    assert set(np.round(expected, 2).tolist()) <= {-6.0, -1.6, 46.8}


def test_evaluation_changes_no_training_parameter_and_runs_every_eval_every_updates():
    on, off = make_train(GRID.replace(eval_every=2)), make_train(GRID)
    state_on, metrics_on = jax.jit(on.train)(jax.random.PRNGKey(1))
    state_off, metrics_off = jax.jit(off.train)(jax.random.PRNGKey(1))
    for a, b in zip(jax.tree.leaves(state_on), jax.tree.leaves(state_off), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(metrics_on["evals"]), [1, 1])  # updates 2 and 4 of 2 chunks of 2
    np.testing.assert_array_equal(np.asarray(metrics_off["evals"]), [0, 0])
    assert np.all(np.isfinite(np.asarray(metrics_on["eval_return_sum"])))
    # every chunk's evaluation is the mean over eval_tasks trials of the chunk's final policy
    final = np.asarray(jax.jit(on.evaluate)(state_on)["return"]).mean()
    assert float(metrics_on["eval_return_sum"][-1]) == pytest.approx(final, rel=1e-5)


# --- PPO's batch ------------------------------------------------------------------------------


def test_advantages_are_normalised_once_over_the_whole_rollout(monkeypatch):
    import hyperjax.train as train

    shapes = []
    original = train.normalise_advantages
    monkeypatch.setattr(train, "normalise_advantages", lambda a: shapes.append(a.shape) or original(a))
    trainer = make_train(GRID)
    state = trainer.init(jax.random.PRNGKey(0))
    state, rollout = jax.eval_shape(trainer.rollout, state)
    jax.eval_shape(trainer.ppo_update, state, rollout)
    assert shapes == [(GRID.num_steps, GRID.num_envs)]  # not once per minibatch of num_envs / 2 envs


def test_running_return_and_its_statistics_match_vecnormalize():
    """VecNormalize (baselines, as VariBAD): ret = ret * gamma + r; ret[done] = 0; ret_rms.update(ret)."""
    rng = np.random.default_rng(0)
    T, E, gamma = 40, 3, 0.9
    rewards = rng.normal(size=(T, E)).astype(np.float32)
    dones = rng.random((T, E)) < 0.15
    ret, rets = np.zeros(E), []
    mean, var, count = 0.0, 1.0, 1e-4  # baselines' RunningMeanStd, one update per step
    for t in range(T):
        ret = ret * gamma + rewards[t]
        ret[dones[t]] = 0.0
        rets.append(ret.copy())
        b_mean, b_var, b_count = ret.mean(), ret.var(), E
        delta, total = b_mean - mean, count + b_count
        var = (var * count + b_var * b_count + delta**2 * count * b_count / total) / total
        mean, count = mean + delta * b_count / total, total

    ours, got = jnp.zeros(E), []
    for t in range(T):
        ours = discounted_return(ours, jnp.asarray(rewards[t]), jnp.asarray(dones[t]), gamma)
        got.append(np.asarray(ours))
    np.testing.assert_allclose(np.stack(got), np.stack(rets), rtol=1e-5, atol=1e-6)
    stats = update_stats(init_stats(), jnp.asarray(np.stack(got)).reshape(-1))  # one batch, as the trainer
    assert float(stats.var) == pytest.approx(var, rel=1e-4)
    assert float(stats.mean) == pytest.approx(mean, rel=1e-4, abs=1e-6)


# --- initialisation ---------------------------------------------------------------------------


def _uniform_bounded(x: np.ndarray, fan_in: int):
    bound = 1 / np.sqrt(fan_in)
    assert np.abs(x).max() <= bound + 1e-7
    assert x.std() == pytest.approx(bound / np.sqrt(3), rel=0.15)  # U(-b, b) has std b / sqrt(3)


def test_embedding_layers_have_pytorch_default_init_and_the_gru_orthogonal_weights():
    cfg = Config(env="grid_world", encoder="varibad", architecture="hypernetwork", init="bias", base_size="XL",
                 gru_size=64, action_embed_dim=32, reward_embed_dim=32, state_embed_dim=32, latent_dim=5,
                 latent_embedding_dim=256, num_envs=4, frames=240)
    trainer = make_train(cfg)
    state = trainer.init(jax.random.PRNGKey(0))
    policy = state.params["params"]["policy"]
    obs_dim, latent = trainer.trial.obs_dim, 2 * cfg.latent_dim
    for name, fan_in in (("state_encoder", obs_dim), ("latent_encoder", latent)):
        for leaf in ("kernel", "bias"):
            _uniform_bounded(np.asarray(policy[name][leaf]), fan_in)
    core = state.encoder.vae.params["params"]["encoder"]["core"]
    fan_ins = {"action_embed": trainer.trial.action_dim, "reward_embed": 1, "state_embed": obs_dim}
    for name, fan_in in fan_ins.items():
        bound = 1 / np.sqrt(fan_in)
        for leaf in ("kernel", "bias"):
            x = np.asarray(core[name][leaf])
            assert np.abs(x).max() <= bound + 1e-7 and x.std() > 0.3 * bound
    gru = core["gru"]
    for gate, p in gru.items():
        k = np.asarray(p["kernel"])  # (in, H): orthonormal columns (in >= H) or rows
        gram = k.T @ k if k.shape[0] >= k.shape[1] else k @ k.T
        np.testing.assert_allclose(gram, np.eye(gram.shape[0]), atol=1e-4, err_msg=gate)
        if "bias" in p:
            np.testing.assert_array_equal(np.asarray(p["bias"]), 0.0)


# --- naive Kaiming stays finite ----------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cheetah_dir_kaiming", "ant_dir_kaiming"])
def test_one_update_of_naive_kaiming_on_mujoco_stays_finite(name):
    """Naive Kaiming generates base weights about fan-in times too large (its actor means reach tens), yet one
    PPO update at a small batch on the CPU leaves every loss and parameter finite."""
    from hyperjax import experiments
    from hyperjax.config import apply_overrides

    config = apply_overrides(experiments.get(name), ["num_envs=32", "frames=800", "updates_per_chunk=1"])
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    after, metrics = jax.jit(trainer.run_chunk)(state)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(after.params))
    assert all(np.isfinite(float(metrics[k])) for k in ("policy_loss", "value_loss", "approx_kl", "entropy"))
