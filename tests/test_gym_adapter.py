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


# ---------------------------------------------------------------------------------------- ids, vector, processes

def test_registered_ids_pass_check_env():
    from hyperjax_envs.gym_adapter import gymnasium_id

    assert gymnasium_id("grid_world") == "hyperjax/GridWorld-v0"
    for env_id in ("hyperjax/GridWorld-v0", "hyperjax/CheetahDir-v0", "hyperjax/AntDir-v0",
                   "hyperjax/WalkerParams-v0", "hyperjax/HumanoidDir-v0"):
        assert env_id in gymnasium.registry
    env = gymnasium.make("hyperjax/GridWorld-v0", seed=3)
    assert isinstance(env.unwrapped, GymnasiumEnv) and env.observation_space.shape == (3,)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]
    one = gymnasium.make("hyperjax/GridWorld-v0", episodes_per_trial=1)
    assert one.observation_space.shape == (2,)  # no done flag with one episode per trial


def test_vector_env_steps_like_single_envs_in_one_call():
    from hyperjax_envs.gym_adapter import JaxVectorEnv

    goal = GridTask(goal=np.array([2, 3], np.int32))
    n, L, N = 3, 15, 4
    vec = gymnasium.make_vec("hyperjax/GridWorld-v0", num_envs=n, vectorization_mode="vector_entry_point",
                             task=goal)
    assert isinstance(vec.unwrapped, JaxVectorEnv) and vec.observation_space.shape == (n, 3)
    singles = [GymnasiumEnv(make("grid_world"), task=goal, seed=i) for i in range(n)]
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (n, 3) and obs.dtype == np.float32
    assert all((s.reset()[0] == o).all() for s, o in zip(singles, obs, strict=True))
    rng = np.random.default_rng(1)
    for t in range(1, L * N + 3):
        actions = rng.integers(0, 5, n)
        obs, rewards, term, trunc, info = vec.step(actions)
        assert obs.shape == (n, 3) and rewards.shape == (n,) and not trunc.any()
        assert (term == (t == L * N)).all() and (info["episode_done"] == (t % L == 0)).all()
        for i, s in enumerate(singles):
            s_obs, s_r, s_term, *_ = s.step(int(actions[i]))
            assert rewards[i] == pytest.approx(s_r) and s_term == term[i]
            if term[i]:  # same step autoreset: obs starts the next trial, final_obs is the state reached
                assert info["_final_obs"][i] and (info["final_obs"][i] == s_obs).all()
                assert obs[i].tolist() == [0.0, 0.0, 0.0]
                s.reset()
            else:
                assert (obs[i] == s_obs).all()
    tasks = vec.unwrapped.current_tasks
    assert tasks.goal.shape == (n, 2) and (tasks.goal == [2, 3]).all()


def test_async_vector_env_refuses_fork_after_jax_with_a_pointer():
    # this test process has run JAX: the default context (fork on Linux) must fail fast and say what to do
    import multiprocessing

    import jax.numpy as jnp
    from hyperjax_envs.gym_adapter import _jax_started

    if multiprocessing.get_start_method(allow_none=False) != "fork":
        pytest.skip("the default start method is not fork here")
    jnp.zeros(1).block_until_ready()
    assert _jax_started()
    grid = make("grid_world")
    envs = gymnasium.vector.AsyncVectorEnv([lambda: GymnasiumEnv(grid)] * 2)
    try:
        envs.reset_async(seed=0)
        with pytest.raises(RuntimeError, match="context='spawn'"):
            envs.reset_wait(timeout=60)
    finally:
        envs.close(terminate=True)


ASYNC_SCRIPT = """
import sys, gymnasium, numpy as np
import hyperjax_envs.gym_adapter  # registers the ids; JAX has not run in this process
from hyperjax_envs.gym_adapter import _jax_started
make = lambda: gymnasium.make("hyperjax_envs.gym_adapter:hyperjax/GridWorld-v0")
context = None if sys.argv[1] == "default" else sys.argv[1]
envs = gymnasium.vector.AsyncVectorEnv([make, make], context=context)
envs.reset(seed=0)
obs, r, term, trunc, info = envs.step(np.array([1, 2]))
envs.close()
print(obs.tolist(), _jax_started())
"""


@pytest.mark.parametrize("context", ["default", pytest.param("spawn", marks=pytest.mark.slow)])
def test_async_vector_env_works_with_spawn_and_with_fork_before_jax(context):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", ASYNC_SCRIPT, context], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    obs, started = r.stdout.strip().rsplit(" ", 1)
    assert eval(obs) == [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]  # actions 1 and 2 from the start (grid_world MOVES)
    assert started == "False"  # the parent never started JAX: with fork, the workers really ran it
