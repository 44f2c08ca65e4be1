"""RL2: the hidden state is reset exactly at trial starts, not at episode boundaries."""

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax.agent import StepInput
from hyperjax.config import Config
from hyperjax.train import make_train

CFG = Config(env="grid_world", frames=4 * 8 * 50, num_envs=8, num_steps=50, gru_size=8, base_size="XS",
             num_minibatches=2, updates_per_chunk=1)


def test_rollout_marks_trial_starts_only_at_trial_boundaries():
    trainer = make_train(CFG)
    state = trainer.init(jax.random.PRNGKey(0))
    starts = []
    for _ in range(3):  # 150 steps: trials of 60 steps straddle rollout boundaries
        state, rollout = trainer.rollout(state)
        traj = rollout.traj
        starts.append(np.asarray(traj.x.trial_start))
        # previous action and reward are blanked at every trial start
        assert np.all(np.asarray(traj.x.prev_reward)[traj.x.trial_start] == 0)
        assert np.all(np.asarray(traj.x.prev_action)[traj.x.trial_start] == 0)
    starts = np.concatenate(starts)  # (150, E)
    expected = (np.arange(150) % 60 == 0)[:, None]
    np.testing.assert_array_equal(starts, np.broadcast_to(expected, starts.shape))


def test_hidden_state_reset_where_trial_starts():
    trainer = make_train(CFG)
    state = trainer.init(jax.random.PRNGKey(0))
    agent, params = trainer.agent, state.params
    B = 6
    h = jax.random.normal(jax.random.PRNGKey(1), (B, CFG.gru_size))
    start = jnp.array([True, False, True, False, False, True])
    x = StepInput(jax.random.normal(jax.random.PRNGKey(2), (B, 3)), jnp.zeros(B, jnp.int32), jnp.zeros(B), start)
    h_masked, _, _ = agent.apply(params, h, x)
    h_zero, _, _ = agent.apply(params, jnp.zeros_like(h), x)
    h_kept, _, _ = agent.apply(params, h, x._replace(trial_start=jnp.zeros(B, bool)))
    s = np.asarray(start)
    np.testing.assert_allclose(np.asarray(h_masked)[s], np.asarray(h_zero)[s], atol=1e-6)
    np.testing.assert_allclose(np.asarray(h_masked)[~s], np.asarray(h_kept)[~s], atol=1e-6)
    assert not np.allclose(np.asarray(h_zero)[~s], np.asarray(h_kept)[~s])
