"""envs/gym_adapter.py: task distributions as gymnasium.Env (grid_world and cheetah_dir)."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hyperjax_envs import Trial, make
from hyperjax_envs.grid_world import GridTask
from hyperjax_envs.gym_adapter import GymnasiumEnv, spaces
from hyperjax_envs.mujoco import CheetahDirTask


@pytest.fixture(scope="module")
def cheetah():
    return make("cheetah_dir")


def test_spaces(cheetah):
    grid = make("grid_world")
    obs, act = spaces(grid)
    assert obs.shape == (2,) and obs.dtype == np.float32 and act == gymnasium.spaces.Discrete(5)
    obs, act = spaces(Trial(grid))
    assert obs.shape == (3,)  # done flag appended (4 episodes per trial)
    assert spaces(Trial(grid, episodes_per_trial=1))[0].shape == (2,)
    obs, act = spaces(Trial(cheetah))
    assert obs.shape == (21,) and isinstance(act, gymnasium.spaces.Box)
    assert act.shape == (6,) and act.dtype == np.float32 and (act.low == -1).all() and (act.high == 1).all()


@pytest.mark.parametrize("name", ["grid_world", "cheetah_dir"])
def test_check_env(name, cheetah):
    env = GymnasiumEnv(cheetah if name == "cheetah_dir" else make(name), seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # unbounded observation Boxes draw a "probably too low/high" warning, as gymnasium's own MuJoCo envs do
    relevant = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not relevant, relevant
    obs, info = env.reset(seed=5)
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs in env.observation_space
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.dtype == np.float32 and isinstance(r, float) and term is False and trunc is False


def test_grid_trial_ends_with_terminated_and_flags():
    env = GymnasiumEnv(make("grid_world"), seed=1)
    obs, _ = env.reset()
    assert obs.tolist() == [0.0, 0.0, 0.0]
    L, N = 15, 4
    rng = np.random.default_rng(0)
    for t in range(1, L * N + 1):
        obs, r, term, trunc, info = env.step(int(rng.integers(5)))
        assert trunc is False and r in (1.0, pytest.approx(-0.1))
        assert info["episode_done"] == (t % L == 0)
        assert term == (t == L * N)
        # done flag: 1 on the first obs of episodes 2..N, and on the terminal obs (the state reached)
        assert obs[-1] == (1.0 if t % L == 0 else 0.0)
        if t % L == 0 and not term:
            assert obs[:2].tolist() == [0.0, 0.0]  # auto-reset within the trial


def test_fixed_task_and_resampled_tasks():
    grid = make("grid_world")
    fixed = GymnasiumEnv(grid, task=GridTask(goal=np.array([4, 4], np.int32)), seed=0)
    free = GymnasiumEnv(grid, seed=0)
    seen_fixed, seen_free = set(), set()
    for _ in range(6):
        for env, seen in ((fixed, seen_fixed), (free, seen_free)):
            env.reset()
            first = tuple(env.current_task.goal.tolist())
            for _ in range(60):  # one whole trial: the task stays
                *_, term, _, _ = env.step(0)
                if not term:
                    assert tuple(env.current_task.goal.tolist()) == first
            seen.add(first)
    assert seen_fixed == {(4, 4)}
    assert len(seen_free) > 1


def test_cheetah_full_trial_and_determinism(cheetah):
    env = GymnasiumEnv(cheetah, task=CheetahDirTask(np.float32(-1.0)), seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (400, 6)).astype(np.float32)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        rewards, terms = [], []
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            rewards.append(r)
            terms.append(term)
        runs.append((np.array(rewards), obs))
        assert terms.index(True) == 399 and sum(terms) == 1  # 2 episodes x 200 steps, no early termination
        assert float(env.current_task.direction) == -1.0
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert np.isfinite(runs[0][0]).all()
