"""ML1 Pick-Place (Meta-World) on MJX: the Sawyer arm must carry a puck to a hidden goal.

Reproduces native Meta-World's `pick-place-v3` as `metaworld.ML1` serves it (3.1.1, `native.py`):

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
  one of them, uniformly; its positions live in the env state;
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
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from hyperjax_envs.metaworld import scene, shaping, tasks
from hyperjax_envs.metaworld.sawyer import quat_from_matrix
from hyperjax_envs.mujoco import base  # noqa: F401  (CPU Cholesky lowering for MJX)
from mujoco import mjx

MOCAP_LOW = np.array([-0.5, 0.40, 0.05], np.float32)
MOCAP_HIGH = np.array([0.5, 1.0, 0.5], np.float32)
HAND_LOW = np.array([-0.525, 0.348, -0.0525], np.float32)
HAND_HIGH = np.array([0.525, 1.025, 0.7], np.float32)
ACTION_SCALE = 0.01
SUCCESS_RADIUS = 0.07
LIFT_THRESHOLD = 0.04


class PickPlaceTask(NamedTuple):
    index: jax.Array  # () int32, which of the split's 50 variations
    obj_init_pos: jax.Array  # (3,) puck position at reset
    goal: jax.Array  # (3,) target position (hidden from the observation)


class PickPlaceState(NamedTuple):
    qpos: jax.Array  # (16,)
    qvel: jax.Array  # (15,)
    qacc_warmstart: jax.Array  # (15,)
    mocap_pos: jax.Array  # (3,)
    prev_obs: jax.Array  # (18,) last step's [hand, gripper, puck pose, padding], for frame stacking
    obj_height: jax.Array  # () puck geom height at reset
    max_placing_dist: jax.Array  # () Meta-World's maxPlacingDist of this reset
    success: jax.Array  # () bool, info["success"] of the last step (False after reset)
    task: PickPlaceTask


class _Compiled(NamedTuple):
    mx: mjx.Model
    data0: mjx.Data
    qpos0: np.ndarray  # hand-reset state, float32
    qvel0: np.ndarray
    warm0: np.ndarray
    mocap0: np.ndarray
    init_tcp: np.ndarray  # (3,) the fingertips' midpoint after the hand reset (Meta-World's init_tcp)
    ids: dict


@functools.cache
def _compiled(*model_args) -> _Compiled:
    m = scene.mjx_model(*model_args)
    d = scene.hand_reset(m)
    ids = {
        "hand": m.body("hand").id,
        "rightclaw": m.body("rightclaw").id,
        "leftclaw": m.body("leftclaw").id,
        "obj": m.body("obj").id,
        "objGeom": m.geom("objGeom").id,
        "right_ee": m.site("rightEndEffector").id,
        "left_ee": m.site("leftEndEffector").id,
        "leftpad": m.body("leftpad").id,
        "rightpad": m.body("rightpad").id,
    }
    init_tcp = (d.site_xpos[ids["right_ee"]] + d.site_xpos[ids["left_ee"]]) / 2.0
    with jax.ensure_compile_time_eval():
        mx = mjx.put_model(m, impl="jax")
        data0 = mjx.make_data(mx)
        quat = scene.MOCAP_QUAT / np.linalg.norm(scene.MOCAP_QUAT)
        data0 = data0.replace(mocap_quat=jnp.asarray(quat[None], jnp.float32))
    f32 = lambda x: np.array(x, np.float32)  # noqa: E731
    return _Compiled(mx, data0, f32(d.qpos), f32(d.qvel), f32(d.qacc_warmstart), f32(d.mocap_pos[0]), f32(init_tcp),
                     ids)


def _caging_v2(obj, tcp, pads, grip, obj_init_pos, init_tcp):
    """Pick-place v2's grasp term: the pads caging the puck in y, the fingertips over it in x-z (its margin
    from the reset positions), and the gripper command closing once the cage is nearly complete.

    The pads' margins use their current positions: Meta-World's `init_left_pad` / `init_right_pad` are views
    of the live body positions (gymnasium's `get_body_com` returns `data.body(name).xpos`, checked on
    metaworld 3.1.1), so that is what native Meta-World computes."""
    pad_margin, xz_margin, obj_radius = 0.05, 0.005, 0.015
    caging = []
    for delta in (pads[0, 1] - obj[1], obj[1] - pads[1, 1]):  # left pad, right pad to the puck, in y
        margin = jnp.abs(jnp.abs(delta) - pad_margin)
        caging.append(shaping.tolerance(delta, obj_radius, pad_margin, margin))
    y_caging = shaping.hamacher(*caging)
    xz = np.array([0, 2])
    xz_margin_reset = jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz]) - xz_margin
    xz_caging = shaping.tolerance(jnp.linalg.norm(tcp[xz] - obj[xz]), 0.0, xz_margin, xz_margin_reset)
    caged = shaping.hamacher(y_caging, xz_caging)
    gripping = jnp.where(caged > 0.97, jnp.clip(grip, 0.0, 1.0), 0.0)
    return (shaping.hamacher(caged, gripping) + caged) / 2.0


def reward_v2(obs, tcp, pads, action, task: PickPlaceTask, init_tcp):
    """(reward, puck-goal distance) of Meta-World's pick-place v2 reward (metaworld 3.x's
    `reward_function_version="v2"`): the grasp term and-ed (Hamacher) with being in place, plus 1 + 5 x in
    place while lifted in the closed gripper, and 10 once within 0.05 of the goal. `obs` is this step's
    observation, `tcp` the fingertips' midpoint, `pads (2, 3)` the left and right pad positions, `action` the
    unclipped action; `init_tcp` the fingertips' midpoint after the hand reset."""
    obj, opened, goal = obs[4:7], obs[3], task.goal
    to_goal = jnp.linalg.norm(obj - goal)
    in_place = shaping.tolerance(to_goal, 0.0, 0.05, jnp.linalg.norm(task.obj_init_pos - goal))
    grasped = _caging_v2(obj, tcp, pads, action[-1], task.obj_init_pos, init_tcp)
    reward = shaping.hamacher(grasped, in_place)
    lifted = (jnp.linalg.norm(obj - tcp) < 0.02) & (opened > 0) & (obj[2] - 0.01 > task.obj_init_pos[2])
    reward = jnp.where(lifted, reward + 1.0 + 5.0 * in_place, reward)
    return jnp.where(to_goal < 0.05, 10.0, reward), to_goal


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
        if self.reward_version not in ("v1", "v2"):
            raise ValueError(f"reward_version {self.reward_version!r} is not implemented; valid: 'v1', 'v2'")

    @property
    def compiled(self) -> _Compiled:
        return _compiled(
            self.puck_sides, self.hand_mesh_collision, self.wall_contacts, self.finger_table_contacts,
            self.iterations, self.ls_iterations,
        )

    @property
    def task_vectors(self) -> np.ndarray:
        """(50, 6) float32 (object xyz, goal xyz) of this split's variations."""
        return tasks.ml1_rand_vecs(self.task_seed, self.split).astype(np.float32)

    def task(self, index) -> PickPlaceTask:
        vec = jnp.asarray(self.task_vectors)[index]
        return PickPlaceTask(jnp.asarray(index, jnp.int32), vec[:3], vec[3:])

    def sample_task(self, key: jax.Array) -> PickPlaceTask:
        return self.task(jax.random.randint(key, (), 0, tasks.N_TASKS))

    def _frame(self, d: mjx.Data) -> jax.Array:
        """(18,) [hand xyz, gripper opening, puck xyz, puck quat xyzw, 7 zeros] of Data's kinematics."""
        ids = self.compiled.ids
        hand = d.xpos[ids["hand"]]
        opening = jnp.clip(jnp.linalg.norm(d.xpos[ids["rightclaw"]] - d.xpos[ids["leftclaw"]]) / 0.1, 0.0, 1.0)
        puck = d.xpos[ids["obj"]]
        quat = quat_from_matrix(d.geom_xmat[ids["objGeom"]])
        return jnp.concatenate([hand, opening[None], puck, quat, jnp.zeros(7, hand.dtype)])

    @staticmethod
    def _obs(frame: jax.Array, prev: jax.Array) -> jax.Array:
        def clip(f):
            return f.at[:3].set(jnp.clip(f[:3], HAND_LOW, HAND_HIGH)).at[3].set(jnp.clip(f[3], -1.0, 1.0))

        return jnp.concatenate([clip(frame), clip(prev), jnp.zeros(3, frame.dtype)])

    def _tcp(self, d: mjx.Data) -> jax.Array:
        ids = self.compiled.ids
        return (d.site_xpos[ids["right_ee"]] + d.site_xpos[ids["left_ee"]]) / 2.0

    def reset(self, key: jax.Array, task: PickPlaceTask):
        del key  # Meta-World's reset is deterministic given the task
        c = self.compiled
        qpos = jnp.asarray(c.qpos0).at[9:12].set(task.obj_init_pos)
        qvel = jnp.asarray(c.qvel0).at[9:15].set(0.0)
        d = mjx.kinematics(c.mx, c.data0.replace(qpos=qpos, qvel=qvel, mocap_pos=jnp.asarray(c.mocap0)[None]))
        frame = self._frame(d)
        obj_height = d.geom_xpos[c.ids["objGeom"], 2]
        height_target = obj_height + LIFT_THRESHOLD
        lifted_start = jnp.concatenate([task.obj_init_pos[:2], height_target[None]])
        max_placing = jnp.linalg.norm(lifted_start - task.goal) + height_target
        state = PickPlaceState(
            qpos, qvel, jnp.asarray(c.warm0), jnp.asarray(c.mocap0), frame, obj_height, max_placing,
            jnp.bool_(False), task,
        )
        return state, self._obs(frame, frame)

    def _reward_v1(self, state: PickPlaceState, obj: jax.Array, tcp: jax.Array, grip: jax.Array):
        goal = state.task.goal
        height_target = state.obj_height + LIFT_THRESHOLD
        reach = jnp.linalg.norm(obj - tcp)
        placing = jnp.linalg.norm(obj - goal)
        reach_xy = jnp.linalg.norm(obj[:2] - tcp[:2])
        z_rew = jnp.abs(tcp[2] - self.compiled.init_tcp[2])
        reach_rew = jnp.where(reach_xy < 0.05, -reach, -reach_xy - 2.0 * z_rew)
        reach_rew = jnp.where(reach < 0.05, -reach + jnp.maximum(grip, 0.0) / 50.0, reach_rew)
        picked = obj[2] >= height_target - 0.01
        dropped = (obj[2] < state.obj_height + 0.005) & (placing > 0.02) & (reach > 0.02)
        lifting = (reach < 0.1) & (obj[2] > state.obj_height + 0.005)
        lift_rew = jnp.where(lifting, 100.0 * jnp.minimum(height_target, obj[2]), 0.0)
        pick_rew = jnp.where(picked & ~dropped, 100.0 * height_target, lift_rew)
        place = 1000.0 * (state.max_placing_dist - placing) + 1000.0 * (
            jnp.exp(-(placing**2) / 0.01) + jnp.exp(-(placing**2) / 0.001)
        )
        place_rew = jnp.where(picked & (reach < 0.1) & ~dropped, jnp.maximum(place, 0.0), 0.0)
        return reach_rew + pick_rew + place_rew, placing

    def step(self, key: jax.Array, state: PickPlaceState, action: jax.Array):
        del key
        c = self.compiled
        action = action.astype(jnp.float32)
        a = jnp.clip(action, -1.0, 1.0)
        mocap = jnp.clip(state.mocap_pos + a[:3] * ACTION_SCALE, MOCAP_LOW, MOCAP_HIGH)
        d = c.data0.replace(
            qpos=state.qpos, qvel=state.qvel, qacc_warmstart=state.qacc_warmstart,
            mocap_pos=mocap[None], ctrl=jnp.stack([a[3], -a[3]]),
        )
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(c.mx, d), None), d, None, length=scene.FRAME_SKIP)
        d = mjx.kinematics(c.mx, d)
        frame = self._frame(d)
        obs = self._obs(frame, state.prev_obs)
        if self.reward_version == "v1":
            reward, placing = self._reward_v1(state, obs[4:7], self._tcp(d), action[3])
        else:
            pads = jnp.stack([d.xpos[c.ids["leftpad"]], d.xpos[c.ids["rightpad"]]])
            reward, placing = reward_v2(obs, self._tcp(d), pads, action, state.task, c.init_tcp)
        success = placing <= SUCCESS_RADIUS
        new = state._replace(
            qpos=d.qpos, qvel=d.qvel, qacc_warmstart=d.qacc_warmstart, mocap_pos=mocap, prev_obs=frame,
            success=success,
        )
        return new, obs, reward.astype(jnp.float32), jnp.bool_(False)

    def success(self, state: PickPlaceState) -> jax.Array:
        """() bool: Meta-World's `info["success"]` of the step that produced `state`."""
        return state.success
