"""Meta-World ML10 on MJX: ten training task classes and five held-out test classes (`tasks.ML10_TRAIN`,
`tasks.ML10_TEST`), each with the 50 task variations `metaworld.ML10(task_seed)` gives it.

An `ML10` env is a mixture (`hyperjax_envs.trial.MixtureTrial`): its `members` are one `sawyer.Sawyer` env
per class of its split, and the batch of trials is divided among them in fixed blocks; each trial draws a
variation of its block's class. Every class shares the observation (39) and action (4) spaces and 500-step
episodes; the goal is hidden from the observation, and a trial is `episodes_per_trial` = 2 episodes (the
reference's `max_rollouts_per_task`, jacooba/hyper `config/metaworld/args_ml10_varibad.py`). The rewards are
Meta-World v2's (the reference's `mw_version` 2).

Requires the `metaworld` extra for the scenes; the task variations do not.
"""

from __future__ import annotations

from dataclasses import dataclass

from hyperjax_envs.metaworld import tasks
from hyperjax_envs.metaworld.families import FAMILIES
from hyperjax_envs.metaworld.sawyer import Sawyer


@dataclass(frozen=True)
class ML10:
    split: str = "train"  # "train": the ten training classes | "test": the five held-out classes
    task_seed: int = 0  # the seed of metaworld.ML10(...) whose variations are used
    episodes_per_trial: int = 2
    hand_mesh_collision: bool = False
    iterations: int = 50
    ls_iterations: int = 50

    obs_dim: int = 39
    action_dim: int = 4
    discrete: bool = False
    episode_length: int = 500

    def __post_init__(self):
        if self.split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {self.split!r}")

    @property
    def class_names(self) -> tuple[str, ...]:
        return tasks.ML10_TRAIN if self.split == "train" else tasks.ML10_TEST

    @property
    def members(self) -> tuple[Sawyer, ...]:
        vecs = tasks.ml10_rand_vecs(self.task_seed, self.split)
        return tuple(
            Sawyer(FAMILIES[name], tuple(map(tuple, vecs[name].astype(float).tolist())), self.episode_length,
                   self.episodes_per_trial, self.hand_mesh_collision, self.iterations, self.ls_iterations)
            for name in self.class_names)
