"""Mixtures of task classes (`MixtureTrial`, the ML10 batching): fixed blocks per class, each stepped by its own
class exactly as a plain `Trial` would, and a short training through the trainer. Two Grid-World variants
(goal rewards 1 and 5) stand in for Meta-World's classes, which need the metaworld extra."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hyperjax_envs import GridWorld, MixtureTrial, Trial, trial_of


@dataclass(frozen=True)
class TwoGrids:
    """A mixture env: the grid with goal reward 1 and the grid with goal reward 5."""

    split: str = "train"
    obs_dim: int = 2
    action_dim: int = 5
    discrete: bool = True
    episode_length: int = 15
    episodes_per_trial: int = 2

    @property
    def members(self):
        return (GridWorld(episodes_per_trial=2), GridWorld(episodes_per_trial=2, goal_reward=5.0))


@dataclass(frozen=True)
class GoalGrid(GridWorld):
    """Grid-World with a success criterion: standing on the goal."""

    def success(self, state):
        return jnp.all(state.pos == state.task.goal)


@dataclass(frozen=True)
class TwoGoalGrids(TwoGrids):
    """TwoGrids with success and named classes."""

    @property
    def class_names(self):
        return ("pays1", "pays5")

    @property
    def members(self):
        return (GoalGrid(episodes_per_trial=2), GoalGrid(episodes_per_trial=2, goal_reward=5.0))


def test_blocks_divide_the_batch_and_refuse_too_few_slots():
    trial = trial_of(TwoGrids())
    assert isinstance(trial, MixtureTrial) and not isinstance(trial_of(GridWorld()), MixtureTrial)
    assert trial.blocks(7) == [4, 3] and trial.blocks(2) == [1, 1]
    with pytest.raises(ValueError, match="cannot hold the 2 task classes"):
        trial.blocks(1)
    with pytest.raises(ValueError, match="takes no task list"):
        trial.reset_batch(jax.random.split(jax.random.key(0), 4), tasks=jnp.zeros(4))


def test_each_block_steps_as_its_own_class():
    mixture = trial_of(TwoGrids())
    n = 7
    keys = jax.random.split(jax.random.key(1), n)
    states, obs = mixture.reset_batch(keys)
    assert obs.shape == (n, mixture.obs_dim)
    actions = jax.random.randint(jax.random.key(2), (40, n), 0, 5)
    plain = [Trial(m, 2) for m in TwoGrids().members]
    member_states = [p.reset_batch(k)[0] for p, k in zip(plain, (keys[:4], keys[4:]), strict=True)]
    rewards = []
    for a in actions:
        states, ts = mixture.step_batch(states, a)
        stepped = [p.step_batch(s, blk) for p, s, blk in zip(plain, member_states, (a[:4], a[4:]), strict=True)]
        member_states = [s for s, _ in stepped]
        for field in ("obs", "reward", "done", "episode_done", "next_obs"):
            np.testing.assert_array_equal(getattr(ts, field),
                                          np.concatenate([getattr(t, field) for _, t in stepped]))
        rewards.append(ts.reward)
    rewards = np.asarray(rewards)
    # the second block's goal pays 5: whatever reaches a goal there is a multiple of 5, never 1
    assert not np.any(np.isclose(rewards[:, 4:], 1.0)) and not np.any(np.isclose(rewards[:, :4], 5.0))


def test_a_mixture_trains_and_logs_its_success_per_class(tmp_path):
    """A run on a mixture: every evaluation's success per class in metrics.csv, per member, on the held-out and
    the training classes; with equal blocks (4 evaluation tasks, 2 classes) a member's success is the mean of
    its classes'."""
    import csv

    from hyperjax.config import Config
    from hyperjax.runner import run

    cfg = Config(env="test_mixture:TwoGoalGrids", encoder="rl2", gru_size=16, num_envs=6, num_minibatches=2,
                 num_steps=30, frames=3600, updates_per_chunk=5, eval_every=5, eval_tasks=4, eval_split="test")
    summary = run("mixture", cfg, 2, tmp_path / "run", progress=False)
    assert np.isfinite(summary["success_mean"])
    with open(tmp_path / "run" / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    solved = 0.0
    for row in rows:
        for series in ("eval_success", "eval_train_success"):
            for label in ("seed_0", "seed_1"):
                classes = [float(row[f"{series}_{c}_{label}"]) for c in ("pays1", "pays5")]
                np.testing.assert_allclose(np.mean(classes), float(row[f"{series}_{label}"]), atol=1e-6)
                solved += sum(classes)
    assert solved > 0  # the check above is not one of zeros only
    for key in ("success_per_class", "train_tasks_success_per_class"):
        assert list(summary[key]) == ["pays1", "pays5"] and np.all(np.isfinite(list(summary[key].values())))


def test_a_trial_of_one_class_plays_from_the_mixture():
    """`hyperjax render` on a mixture run: `--task` picks the class, whose trial is its block of a batch of one
    trial per class, played as the trainer plays it; a class past the last gets one clear error."""
    from types import SimpleNamespace

    from hyperjax.config import Config
    from hyperjax.playback import PlaybackError, play_trial
    from hyperjax.train import make_train

    cfg = Config(env="test_mixture:TwoGrids", encoder="rl2", gru_size=16, num_envs=6, num_minibatches=2,
                 num_steps=30, frames=1800)
    trainer = make_train(cfg)
    state = trainer.init(jax.random.key(0))
    run = SimpleNamespace(trainer=trainer, member=lambda i: state, config=cfg)
    states, length, trial_return = play_trial(run, task=1, greedy=False, seed=3)
    assert length == 2 * 15
    k_reset, k_play = jax.random.split(jax.random.PRNGKey(3))
    _, ts, acted_in = trainer.play(state, trainer.reset_envs(k_reset, 2), k_play, length, False)
    np.testing.assert_allclose(trial_return, np.asarray(ts.reward[:, 1]).sum(), rtol=1e-6)
    np.testing.assert_array_equal(states.env_state.pos, np.asarray(acted_in[1].env_state.pos[:, 0]))
    assert not np.array_equal(states.env_state.pos, np.asarray(acted_in[0].env_state.pos[:, 0]))
    with pytest.raises(PlaybackError, match="this mixture has 2 task classes"):
        play_trial(run, task=2)
    from hyperjax.analysis import AnalysisError, task_set

    with pytest.raises(AnalysisError, match="mixture of task classes"):
        task_set(run)


def test_evaluating_a_mixture_run_gives_each_class_its_block():
    """`hyperjax eval` on a mixture run: each member's figures per class (by `MixtureTrial.blocks`) besides the
    total, in eval.json and the printed table; fewer tasks than classes is one clear error."""
    from types import SimpleNamespace

    from hyperjax.config import Config
    from hyperjax.playback import PlaybackError, eval_table, evaluate_run
    from hyperjax.train import make_train

    cfg = Config(env="test_mixture:TwoGrids", encoder="rl2", gru_size=16, num_envs=6, num_minibatches=2,
                 num_steps=30, frames=1800)
    trainer = make_train(cfg)
    state = jax.tree.map(lambda x: x[None], trainer.init(jax.random.key(0)))  # one member
    run = SimpleNamespace(trainer=trainer, state=state, config=cfg, members=SimpleNamespace(size=1, inits=None),
                          labels=["seed_0"], path="run", experiment="test", step=0)
    result = evaluate_run(run, tasks=7, greedy=False, seed=1)
    member = result["members"]["seed_0"]
    assert list(member["classes"]) == ["class0", "class1"]
    first, second = member["classes"]["class0"]["returns"], member["classes"]["class1"]["returns"]
    assert (len(first), len(second)) == (4, 3) and first + second == member["returns"]
    # a trial's 30 steps pay the step penalty p off the goal and the class's goal reward g on it: the return is
    # 30 p + k (g - p) for k steps on the goal, an integer k for its own class's g
    p = GridWorld().step_penalty
    for returns, g in ((first, 1.0), (second, 5.0)):
        k = (np.asarray(returns) - 30 * p) / (g - p)
        np.testing.assert_allclose(k, np.round(k), atol=1e-4)
    assert "  class1: " in eval_table(result)
    with pytest.raises(PlaybackError, match="cannot hold the 2 task classes"):
        evaluate_run(run, tasks=1)
