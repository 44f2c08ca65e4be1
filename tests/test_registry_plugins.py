"""Task distributions named from outside the project: MODULE:FACTORY, `hyperjax.envs` entry points, and the
example in examples/meta_env/ trained through `make_train`."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hyperjax_envs import Trial, registry

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
POINT_GOAL = "meta_env.point_goal:PointGoal"


@pytest.fixture
def examples_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    for name in [m for m in sys.modules if m == "meta_env" or m.startswith("meta_env.")]:
        monkeypatch.delitem(sys.modules, name)


def test_module_factory_is_imported_on_demand(examples_on_path):
    assert "meta_env.point_goal" not in sys.modules
    factory = registry.resolve(POINT_GOAL)
    assert "meta_env.point_goal" in sys.modules and factory.__name__ == "PointGoal"
    env = registry.make(POINT_GOAL, episode_length=7)
    assert env.episode_length == 7 and env.obs_dim == 2 and not env.discrete


@pytest.mark.parametrize("name, message", [
    ("no_such_env", "unknown environment 'no_such_env'; valid: ant_dir, cheetah_dir, grid_world"),
    ("no_such_module_xyz:Env", "cannot import 'no_such_module_xyz' (ModuleNotFoundError"),
    ("meta_env.point_goal:Missing", "'meta_env.point_goal' has no 'Missing'"),
    ("meta_env.point_goal:", "write MODULE:FACTORY"),
    ("math:pi", "is not callable"),
    ("collections:OrderedDict", "is not an Env (envs/core.py): it lacks obs_dim"),
])
def test_bad_names_are_refused_in_one_line(examples_on_path, name, message):
    with pytest.raises(ValueError) as e:
        registry.make(name)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_entry_points_of_installed_packages_are_names(tmp_path, monkeypatch, examples_on_path):
    # an installed distribution, as pip leaves it: a dist-info folder with entry_points.txt on sys.path
    info = tmp_path / "my_tasks-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-tasks\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[hyperjax.envs]\npoint_goal = {POINT_GOAL}\nbroken = nowhere_xyz:X\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert {"point_goal", "broken", "grid_world"} <= set(registry.names())
    assert registry.make("point_goal").action_dim == 2
    with pytest.raises(ValueError, match="entry point 'nowhere_xyz:X' cannot be loaded"):
        registry.resolve("broken")


def test_point_goal_rewards_are_minus_the_distance(examples_on_path):
    env = registry.make(POINT_GOAL)
    trial = Trial(env)
    goals = jax.vmap(env.sample_task)(jax.random.split(jax.random.PRNGKey(0), 256)).goal
    np.testing.assert_allclose(np.linalg.norm(goals, axis=1), 1.0, rtol=1e-5)
    assert (goals[:, 1] >= 0).all() and goals[:, 0].min() < -0.9 and goals[:, 0].max() > 0.9
    state, obs = trial.reset(jax.random.PRNGKey(1))
    goal = np.asarray(state.task.goal)
    state, ts = jax.jit(trial.step)(state, jnp.asarray(goal * 10))  # a full step towards the goal
    np.testing.assert_allclose(ts.reward, -np.linalg.norm(np.clip(goal * 10, -1, 1) * 0.1 - goal), rtol=1e-5)
    assert trial.obs_dim == 3  # the done flag of N = 2 episodes per trial


def test_point_goal_trains_through_make_train(examples_on_path):
    from hyperjax.config import Config
    from hyperjax.train import make_train

    config = Config(env=POINT_GOAL, encoder="rl2", gru_size=8, base_size="XS", num_envs=8, num_steps=40,
                    num_minibatches=1, ppo_epochs=1, updates_per_chunk=2, frames=8 * 40 * 2 * 3)
    trainer = make_train(config)
    assert trainer.trial.obs_dim == 3 and not trainer.trial.discrete
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    metrics = jax.device_get(metrics)
    assert metrics["trials"].shape == (3,) and metrics["trials"].sum() > 0
    for k, v in metrics.items():
        assert np.isfinite(v).all(), k
    per_trial = metrics["trial_return_sum"].sum() / metrics["trials"].sum()
    assert -40 * 3.0 < per_trial < 0  # 40 steps a trial, each step at most 3 from the goal
