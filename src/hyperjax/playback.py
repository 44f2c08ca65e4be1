"""Evaluate and watch a trained run: `hyperjax eval RUN` and `hyperjax render RUN`.

Both act through the trainer's own functions on a run loaded by `hyperjax.analysis.load_run`: evaluation is
`Trainer.evaluate` (the training metric's code, on more tasks), rendering plays one trial with
`Trainer.play` and draws the states it acted in (`hyperjax.render`).
"""

from __future__ import annotations

import json
import math
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax.metrics_log import mean_se


class PlaybackError(RuntimeError):
    """A run or a request that cannot be evaluated or rendered; one line for the user."""


def evaluate_run(run, tasks: int = 16, greedy: bool = True, seed: int = 0, test: bool = False) -> dict:
    """Every member of `run` on the same `tasks` fresh tasks (one whole trial each, drawn from `seed`) of the
    run's evaluation split (`test`: the task's held-out split): per member the mean and s.e. over tasks of
    the trial return (and the fraction of episodes solved, for tasks with a success criterion), and the mean
    and s.e. over members. On a mixture of task classes (ML10) the tasks are divided among the classes in
    `MixtureTrial.blocks` and each member's figures are given per class too (`classes`, by
    `MixtureTrial.class_names`)."""
    from hyperjax_envs import MixtureTrial

    from hyperjax.config import ConfigError
    from hyperjax.train import make_train

    if tasks < 1:
        raise PlaybackError(f"--tasks must be at least 1, got {tasks}")
    trainer = run.trainer
    if test and run.config.eval_split != "test":
        try:
            trainer = make_train(run.config.replace(eval_split="test"), run.members.inits)
        except ConfigError as e:
            raise PlaybackError(f"--test: {e}") from None
    trial = trainer.eval_trial or trainer.trial
    blocks = None
    if isinstance(trial, MixtureTrial):
        try:
            blocks = np.cumsum([0, *trial.blocks(tasks)])
        except ValueError as e:
            raise PlaybackError(f"--tasks {tasks}: {e}") from None
        names = trial.class_names
    keys = jnp.stack([jax.random.PRNGKey(seed)] * run.members.size)
    evaluate = jax.jit(jax.vmap(partial(trainer.evaluate, tasks=tasks, greedy=greedy)))
    result = jax.device_get(evaluate(run.state, keys))  # (members, tasks) each
    with_success = trial.has_success

    def figures(i, rows=slice(None)):
        r = np.asarray(result["return"][i])[rows]
        m, se = mean_se(r)
        out = {"return_mean": m, "return_se": se, "returns": [float(x) for x in r]}
        if with_success:
            out["success"] = float(np.mean(np.asarray(result["success"][i])[rows]))
        return out

    members = {}
    for i, label in enumerate(run.labels):
        members[label] = figures(i)
        if blocks is not None:
            members[label]["classes"] = {name: figures(i, slice(blocks[k], blocks[k + 1]))
                                         for k, name in enumerate(names)}
    mean, se = mean_se([m["return_mean"] for m in members.values()])
    split = "test" if test else run.config.eval_split
    return {"run": str(run.path), "experiment": run.experiment, "checkpoint": run.step, "tasks": tasks,
            "split": split, "greedy": greedy, "seed": seed, "return_mean": mean, "return_se": se,
            "members": members}


def write_eval(result: dict, path: Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(result, indent=2))
    return path


def eval_table(result: dict) -> str:
    """The evaluation as a text table: member, mean trial return, s.e. over tasks."""
    width = max(len("member"), *(len(k) for k in result["members"]))
    lines = [f"{'member':{width}s}  return (mean ± s.e. over {result['tasks']} tasks, "
             f"{'greedy' if result['greedy'] else 'sampled'})"]
    for label, m in result["members"].items():
        success = f"   success {100 * m['success']:.1f}%" if "success" in m else ""
        lines.append(f"{label:{width}s}  {m['return_mean']:.2f} ± {m['return_se']:.2f}{success}")
        for name, c in m.get("classes", {}).items():
            success = f"   success {100 * c['success']:.1f}%" if "success" in c else ""
            lines.append(f"  {name}: {c['return_mean']:.2f} ± {c['return_se']:.2f} over {len(c['returns'])}{success}")
    if len(result["members"]) > 1 and math.isfinite(result["return_mean"]):
        lines.append(f"{'all':{width}s}  {result['return_mean']:.2f} ± {result['return_se']:.2f} (over members)")
    return "\n".join(lines)


def play_trial(run, member: int = 0, task: int = 0, greedy: bool = True, seed: int = 0, initial: bool = False):
    """One trial of task number `task` of `analysis.task_set(run)` by member `member` (`initial`: by the
    freshly initialised policy of its config) -> (the TrialState acted in at each step, leaves (T, ...),
    the trial's length, its return). For a mixture of task classes (ML10) `task` numbers the class
    (`env.class_names`), and the trial draws one of its variations."""
    from hyperjax_envs import MixtureTrial

    from hyperjax.analysis import task_set

    trainer = run.trainer
    classes = trainer.trial.env.members if isinstance(trainer.trial, MixtureTrial) else None
    if classes is not None:  # one trial per class, the class's block of the batch is that one trial
        n, one, slot = len(classes), None, task
        what = f"this mixture has {n} task classes"
    else:
        tasks = task_set(run)
        n, slot = int(jax.tree.leaves(tasks)[0].shape[0]), 0
        one = jax.tree.map(lambda x: x[task:task + 1], tasks)
        what = f"this task set has {n} tasks"
    if not 0 <= task < n:
        raise PlaybackError(f"--task {task} out of range: {what} (0..{n - 1})")
    state = run.member(member)
    if initial:
        state = jax.jit(trainer.init)(jax.random.PRNGKey(seed))
    k_reset, k_play = jax.random.split(jax.random.PRNGKey(seed))

    @jax.jit
    def play(state):
        env = trainer.reset_envs(k_reset, 1 if classes is None else n, one)
        return trainer.play(state, env, k_play, trainer.trial.max_trial_length, greedy)

    _, ts, acted_in = jax.device_get(play(state))
    if classes is not None:
        acted_in = acted_in[task]  # the members' TrialStates, each of one trial
    done = np.asarray(ts.done[:, slot])
    length = int(np.argmax(done)) + 1 if done.any() else len(done)
    trial_return = float(np.asarray(ts.reward[:length, slot]).sum())
    return jax.tree.map(lambda x: np.asarray(x)[:length, 0], acted_in), length, trial_return


def render_run(run, out: Path, member: int = 0, task: int = 0, greedy: bool = True, seed: int = 0,
               initial: bool = False, width: int = 480, height: int = 360) -> tuple[Path, int, float]:
    """A video (MuJoCo: .mp4, Grid-World: .gif) of one trial -> (the file, its frames, the trial return)."""
    from hyperjax_envs import MixtureTrial

    from hyperjax import render

    states, length, trial_return = play_trial(run, member, task, greedy, seed, initial)
    env = run.trainer.trial.env
    if isinstance(run.trainer.trial, MixtureTrial):  # the trial ran on class `task`
        env = env.members[task]
    out = Path(out)
    if hasattr(states.env_state, "body_pos"):  # a Meta-World Sawyer: objects placed by moving bodies
        frames = render.render_mujoco(env.compiled.mj, states.env_state.qpos, body_pos=states.env_state.body_pos,
                                      width=width, height=height, camera="corner")
        frames = np.ascontiguousarray(frames[:, ::-1, ::-1])  # the scenes' "corner" camera is rolled by 180 degrees
        fps = 1.0 / env.dt
    elif hasattr(states.env_state, "qpos"):  # an MJX locomotion task
        frames = render.render_mujoco(env.compiled.mj, states.env_state.qpos, width=width, height=height)
        fps = 1.0 / env.dt
    elif hasattr(states.env_state, "pos"):  # Grid-World
        frames = render.render_grid(states.env_state.pos, np.asarray(states.task.goal[0]), size=env.size)
        fps = 4.0
    else:
        raise PlaybackError(f"no renderer for the task {run.config.env!r} (its state has no qpos or pos)")
    return render.write_video(frames, out, fps=fps), length, trial_return
