"""Grid-World facts (SPEC section 3) and the trial wrapper's bookkeeping."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hyperjax_envs import GridWorld, Trial
from hyperjax_envs.grid_world import MOVES, goal_cells


def test_21_goals_none_in_start_block():
    goals = goal_cells()
    assert goals.shape == (21, 2)
    assert len({tuple(g) for g in goals}) == 21
    for g in goals:
        assert not (g[0] < 2 and g[1] < 2)
    assert np.all((goals >= 0) & (goals < 5))


def test_sampled_goals_cover_all_21_uniformly():
    env = GridWorld()
    tasks = jax.vmap(env.sample_task)(jax.random.split(jax.random.PRNGKey(0), 21_000))
    cells, counts = np.unique(np.asarray(tasks.goal), axis=0, return_counts=True)
    assert len(cells) == 21
    assert set(map(tuple, cells)) == set(map(tuple, goal_cells()))
    assert counts.min() > 800 and counts.max() < 1200  # 1000 expected each


def test_rewards_moves_and_no_termination_at_goal():
    env = GridWorld()
    task = env.sample_task(jax.random.PRNGKey(0))._replace(goal=jnp.array([2, 0], jnp.int32))
    state, obs = env.reset(None, task)
    assert obs.tolist() == [0.0, 0.0]
    state, obs, r, term = env.step(None, state, 2)  # right -> (1, 0)
    assert obs.tolist() == [1.0, 0.0] and float(r) == pytest.approx(-0.1) and not term
    state, obs, r, term = env.step(None, state, 2)  # right -> (2, 0), the goal
    assert float(r) == 1.0 and not term
    state, obs, r, _ = env.step(None, state, 0)  # noop on goal keeps paying
    assert float(r) == 1.0
    state, obs, r, _ = env.step(None, state, 3)  # down off the grid is clipped
    assert obs.tolist() == [2.0, 0.0] and float(r) == 1.0
    assert MOVES.tolist() == [[0, 0], [0, 1], [1, 0], [0, -1], [-1, 0]]


def test_trial_has_four_15_step_episodes_and_task_fixed_within_trial():
    trial = Trial(GridWorld())
    assert trial.n_episodes == 4 and trial.obs_dim == 3 and trial.max_trial_length == 60
    state, obs = trial.reset(jax.random.PRNGKey(1))
    step = jax.jit(trial.step)
    goals, episode_ends, trial_ends, flags = [], [], [], []
    for t in range(180):
        goals.append(tuple(np.asarray(state.task.goal)))
        state, ts = step(state, jnp.int32(t % 5))
        flags.append(float(ts.obs[-1]))
        if ts.episode_done:
            episode_ends.append(t + 1)
        if ts.done:
            trial_ends.append(t + 1)
    assert episode_ends == list(range(15, 181, 15))
    assert trial_ends == [60, 120, 180]
    for start in (0, 60, 120):
        assert len(set(goals[start:start + 60])) == 1  # constant within a trial
    # the done flag marks the first observation of episodes 2-4, never a new trial's first obs
    assert [i + 1 for i, f in enumerate(flags) if f == 1.0] == [e for e in episode_ends if e % 60]


def test_tasks_resampled_across_trials():
    trial = Trial(GridWorld())
    state, _ = jax.vmap(trial.reset)(jax.random.split(jax.random.PRNGKey(2), 256))
    before = np.asarray(state.task.goal)

    def run(state, _):
        state, _ = jax.vmap(trial.step)(state, jnp.zeros(256, jnp.int32))
        return state, None

    state, _ = jax.lax.scan(run, state, None, length=60)
    after = np.asarray(state.task.goal)
    changed = np.any(before != after, axis=1).mean()
    assert 0.85 < changed < 1.0  # a fresh draw repeats the old goal with probability 1/21


def test_single_episode_trial_has_no_done_flag():
    trial = Trial(GridWorld(), episodes_per_trial=1)
    _, obs = trial.reset(jax.random.PRNGKey(0))
    assert obs.shape == (2,) and trial.obs_dim == 2
