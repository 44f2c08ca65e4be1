"""ML1 Pick-Place (Meta-World) on MJX: the Sawyer arm must carry a puck to a hidden goal.

Reproduces native Meta-World's `pick-place-v3` as `metaworld.ML1` serves it (3.1.1, `native.py`): a
`sawyer.Sawyer` env of the `PickPlace` family (`families/objects.py`) over ML1's task variations, so its
mechanics are every Sawyer class's:

* scene: metaworld's installed MJCF (`scene.py`), with the MJX collision changes listed there
  (the puck collides as a `puck_sides`-gon prism; finger-box margins 0; hand mesh off by default);
* control: per step the mocap (weld-attached to the hand) moves by clip(a[:3], -1, 1) * 0.01,
  clipped to the box [-0.5, 0.4, 0.05]..[0.5, 1.0, 0.5], mocap quaternion (1, 0, 1, 0); the two
  gripper actuators get ctrl (a[3], -a[3]) (MuJoCo clamps to their ctrlrange [-1, 1]); 5 MuJoCo
  steps of 0.0025 s per env step; then a kinematics pass (Meta-World's `mj_forward`) for the obs;
* observation (39): [hand xyz, gripper opening, puck xyz, puck quaternion (x, y, z, w) as
  scipy's `Rotation.from_matrix(...).as_quat()` of the puck geom's frame, 7 zeros] for this step
  and the previous one (18 + 18), then the goal, zeroed as in ML1 (partially observable). Hand
  positions are clipped to [-0.525, 0.348, -0.0525]..[0.525, 1.025, 0.7]. At reset both frames
  are the reset frame;
* reward: `reward_version="v1"`, the pick-place reward of Meta-World v1 as metaworld 3.x computes it
  with `reward_function_version="v1"` (reach + pick + place terms, `heightTarget` = puck height at
  reset + 0.04). The paper (Beck et al. 2022) reports Pick-Place on Meta-World v1. As in
  metaworld 3.x, "pick completed" is re-evaluated each step (Meta-World v1's own env latched it for
  the episode). The reach term's gripper bonus max(a[3], 0) / 50 uses the raw, unclipped action, as
  native Meta-World does. `reward_version="v2"`: Meta-World v2's shaped reward (`reward_v2`, in [0, 10]),
  which the reference's config selects by default (`mw_version` 2) and ML10 uses;
* success: ||puck - goal|| <= 0.07 after the step (`info["success"]`); `success(state)` returns it;
* tasks: the 50 train or 50 test (object, goal) positions of `metaworld.ML1("pick-place-v3",
  seed=task_seed)` (`tasks.py`, Meta-World's sampling rule, checked against the package); a task is
  one of them, uniformly; its vector (object xyz, goal xyz) lives in the env state;
* reset: the hand reset Meta-World runs from `mj_resetData` (task-independent, run once natively
  per model, `scene.hand_reset`), then the puck placed at the task's position at rest;
* episodes of 500 steps, never terminated early; the trial is `episodes_per_trial` = 2 episodes
  (the reference's `max_rollouts_per_task` for ML1).

Reference settings (jacooba/hyper, `config/metaworld/args_ml1_pickplace_varibad.py` and the
experiment set for Table 2): 5e7 frames, 8 processes x 600 policy steps per update, 2 episodes per
trial for training. Its evaluation (`utils/evaluation.py`, `metalearner.py`) runs 10 episodes per
task, in the train and in the test tasks, with the policy's mode; per episode a task counts as
solved when `info["success"]` is 1 in any step of it ("Meta-Episode Success Frac" = that fraction,
averaged over tasks and the 10 episodes). Its config's default `mw_version` is 2 (the experiment set
does not override it), while the paper names v1 for Pick-Place; `reward_version` records the choice.

Requires the `metaworld` extra (the scene comes from the installed package); the task positions do not.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
from hyperjax_envs.metaworld import tasks
from hyperjax_envs.metaworld.families.objects import PickPlace
from hyperjax_envs.metaworld.sawyer import Compiled, Sawyer, SawyerState, SawyerTask


@dataclass(frozen=True)
class ML1PickPlace:
    split: str = "train"  # "train" | "test": which 50 variations of ML1
    task_seed: int = 0  # the seed of metaworld.ML1(...) whose variations are used
    reward_version: str = "v1"
    episode_length: int = 500
    episodes_per_trial: int = 2
    puck_sides: int = 16
    hand_mesh_collision: bool = False
    wall_contacts: bool = True
    finger_table_contacts: bool = True
    iterations: int = 50
    ls_iterations: int = 50

    obs_dim: int = 39
    action_dim: int = 4
    discrete: bool = False

    def __post_init__(self):
        if self.split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {self.split!r}")
        self.sawyer  # noqa: B018  (validates the reward version)

    @functools.cached_property
    def sawyer(self) -> Sawyer:
        """The env itself: the `PickPlace` family over this split's variations."""
        family = PickPlace(self.reward_version, self.puck_sides, self.wall_contacts, self.finger_table_contacts)
        vectors = tuple(map(tuple, tasks.ml1_rand_vecs(self.task_seed, self.split).astype(float).tolist()))
        return Sawyer(family, vectors, self.episode_length, self.episodes_per_trial, self.hand_mesh_collision,
                      self.iterations, self.ls_iterations)

    @property
    def compiled(self) -> Compiled:
        return self.sawyer.compiled

    def task(self, index) -> SawyerTask:
        return self.sawyer.task(index)

    def sample_task(self, key: jax.Array) -> SawyerTask:
        return self.sawyer.sample_task(key)

    def reset(self, key: jax.Array, task: SawyerTask):
        return self.sawyer.reset(key, task)

    def step(self, key: jax.Array, state: SawyerState, action: jax.Array):
        return self.sawyer.step(key, state, action)

    def success(self, state: SawyerState) -> jax.Array:
        """() bool: Meta-World's `info["success"]` of the step that produced `state`."""
        return self.sawyer.success(state)
