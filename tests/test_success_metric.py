"""Meta-test success, as Table 2 reports it: evaluation on a task's held-out split, the fraction of evaluation
episodes in which its success criterion held at some step, summary.json's `success_*` and `hyperjax report`'s
Table 2, and the same evaluation on training tasks beside it — on a Grid-World with a success criterion and a
train/test split of its goals."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hyperjax_envs.grid_world import GridTask, GridWorld
from hyperjax_envs.registry import register

from hyperjax.config import Config, ConfigError
from hyperjax.report import load_runs, table2, table2_cells
from hyperjax.runner import run
from hyperjax.train import EVAL_STREAM, make_train

TEST_GOALS = np.asarray([[0, 4], [1, 4], [4, 4]], np.int32)  # the held-out goals; training draws the others
TRAIN_GOALS = np.asarray([[x, y] for x in range(5) for y in range(5) if (x > 1 or y > 1) and [x, y] not in
                          TEST_GOALS.tolist()], np.int32)


@dataclass(frozen=True)
class SplitGrid(GridWorld):
    """Grid-World whose goals are split into train and test variations; solved when the agent is on the goal."""

    split: str = "train"

    def sample_task(self, key):
        goals = jnp.asarray(TEST_GOALS if self.split == "test" else TRAIN_GOALS)
        return GridTask(goal=goals[jax.random.randint(key, (), 0, goals.shape[0])])

    def success(self, state):
        return jnp.all(state.pos == state.task.goal)


register("split_grid", SplitGrid)
CFG = Config(env="split_grid", encoder="rl2", architecture="standard", base_size="XS", gru_size=8, num_envs=8,
             num_steps=30, num_minibatches=2, frames=8 * 30 * 2, updates_per_chunk=1, eval_every=1, eval_tasks=12,
             eval_split="test", eval_episodes=3, checkpoint_min_seconds=0)


def test_evaluation_uses_the_held_out_split_and_counts_solved_episodes():
    trainer = make_train(CFG)
    assert trainer.eval_trial.env.split == "test" and trainer.eval_trial.n_episodes == 3
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    head = state.params["params"]["policy"]["actor"]["head"]
    params = jax.tree.map(lambda x: x, state.params)
    params["params"]["policy"]["actor"]["head"] = {"kernel": jnp.zeros_like(head["kernel"]),
                                                   "bias": jnp.zeros_like(head["bias"]).at[1].set(1.0)}  # "up"
    result = jax.jit(trainer.evaluate)(state._replace(params=params))
    k_reset, _ = jax.random.split(jax.random.fold_in(state.key, EVAL_STREAM))
    goals = np.asarray(trainer.reset_envs(k_reset, CFG.eval_tasks, trial=trainer.eval_trial).trial_state.task.goal)
    assert {tuple(g) for g in goals} <= {tuple(g) for g in TEST_GOALS}  # only held-out goals are evaluated
    # going up from (0, 0) passes (0, 4) in every episode and never (1, 4) or (4, 4)
    np.testing.assert_array_equal(np.asarray(result["success"]), [float(tuple(g) == (0, 4)) for g in goals])
    y = np.minimum(np.arange(1, 16), 4)
    want = [3 * np.sum(np.where((gx == 0) & (y == gy), 1.0, -0.1)) for gx, gy in goals]  # 3 episodes
    np.testing.assert_allclose(np.asarray(result["return"]), want, rtol=1e-5)
    # the same evaluation on training tasks (logged beside it): "up" solves the training goals of column 0
    assert trainer.train_eval_trial.env.split == "train" and trainer.train_eval_trial.n_episodes == 3
    on_train = jax.jit(lambda s: trainer.evaluate(s, trial=trainer.train_eval_trial))(state._replace(params=params))
    goals = np.asarray(trainer.reset_envs(k_reset, CFG.eval_tasks, trial=trainer.train_eval_trial)
                       .trial_state.task.goal)
    assert {tuple(g) for g in goals} <= {tuple(g) for g in TRAIN_GOALS}
    np.testing.assert_array_equal(np.asarray(on_train["success"]), (goals[:, 0] == 0).astype(np.float32))


def test_a_task_without_a_split_refuses_test_evaluation():
    with pytest.raises(ConfigError, match="no held-out split"):
        make_train(CFG.replace(env="grid_world"))


def test_success_reaches_metrics_summary_and_table2(tmp_path, monkeypatch):
    import hyperjax.report as report

    monkeypatch.setitem(report.PAPER_TABLE2, "split_grid", {"standard": (50.0, 5.0)})
    monkeypatch.setitem(report.TABLE2_TITLES, "split_grid", "Split Grid")
    summary = run("split_grid_standard", CFG, 2, tmp_path / "split_grid_standard", progress=False)
    assert set(summary["success_per_member"]) == {"seed_0", "seed_1"}
    assert 0.0 <= summary["success_mean"] <= 1.0 and 0.0 <= summary["train_tasks_success_mean"] <= 1.0
    assert set(summary["train_tasks_success_per_member"]) == {"seed_0", "seed_1"}
    header = (tmp_path / "split_grid_standard" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"eval_success_mean", "eval_success_seed_0", "eval_success_seed_1", "eval_train_success_mean",
            "eval_train_return_seed_1"} <= set(header)
    md = table2(table2_cells(load_runs(tmp_path)))
    assert "Split Grid (ours)" in md and "50.0 ± 5.0" in md and "Standard" in md


def test_summary_window_and_the_success_rate_chosen_on_training_tasks():
    """`metric_window` sets the averaged final fraction of training (ML10's 10%); of a learning-rate sweep with
    held-out evaluation, the reported success is the rate with the best success on the training tasks."""
    from hyperjax.rundir import Members
    from hyperjax.runner import summarise

    frames = np.arange(1, 101) * 1000.0  # 100 chunks
    members = Members(seeds=2, lrs=(1e-3, 1e-4), inits=("bias",))
    ramp = np.linspace(0.0, 1.0, 100)[:, None]
    test = np.repeat(ramp, 4, axis=1) * np.array([0.9, 0.9, 0.4, 0.4])  # 1e-3 better on the test tasks ...
    on_train = np.repeat(ramp, 4, axis=1) * np.array([0.5, 0.5, 0.8, 0.8])  # ... 1e-4 on the training tasks
    returns = np.ones((100, 4))
    wide = summarise(frames, returns, members, {}, 1.0, returns, test, on_train, window=0.1)
    narrow = summarise(frames, returns, members, {}, 1.0, returns, test, on_train, window=0.01)
    assert wide["success_lr"] == 1e-4 and wide["metric_window"] == 0.1
    np.testing.assert_allclose(wide["success_mean"], 0.4 * ramp[90:, 0].mean())  # chunks 91..100: > 90% of frames
    np.testing.assert_allclose(narrow["success_mean"], 0.4 * ramp[-1, 0])  # the last chunk alone
    np.testing.assert_allclose(wide["train_tasks_success_mean"], 0.8 * ramp[90:, 0].mean())
    assert "last 10% of training" in wide["metric"]
