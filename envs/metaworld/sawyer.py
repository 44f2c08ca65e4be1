"""Meta-World v2's Sawyer task classes on MJX: one env for every class, a `Family` describing each.

native Meta-World (metaworld 3.1.1, `SawyerXYZEnv`) runs every task class through the same mechanics, which
`Sawyer` reproduces once:

* control: per step the mocap (weld-attached to the hand) moves by clip(a[:3], -1, 1) * 0.01, clipped to the
  class's hand box (`Family.hand_low` / `hand_high`); the gripper actuators get ctrl (a[3], -a[3]); 5 MuJoCo
  steps of 0.0025 s; then a kinematics pass (Meta-World's `mj_forward`) for the observation;
* observation (39): [hand xyz, gripper opening, the class's objects (`Family.objects`, 14 entries: up to two
  (position, quaternion) pairs, zero-padded)] for this step and the previous one, then the goal, zeroed as
  in the ML benchmarks. Hand positions are clipped to [-0.525, 0.348, -0.0525]..[0.525, 1.025, 0.7] and the
  gripper opening to [-1, 1] (the observation space's bounds; the reward reads the clipped observation);
* reset: Meta-World's hand reset (50 x mocap to `Family.hand_init` and 5 steps, from `mj_resetData`,
  run once natively per class, `scene.hand_reset`), then `Family.place` puts the objects where the task's
  vector says (joint positions, and body positions of the model for fixtures such as a drawer or a door),
  then a kinematics pass; `Family.constants` reads what the reward needs of that reset. A class whose native
  reset runs no kinematics after the hand reset (`Family.reset_kinematics` False) observes, and reads its
  constants from, the hand reset's own kinematics instead (those of the state before its last MuJoCo step,
  with the task's body positions), as native Meta-World does;
* a task is one of the class's task vectors (`Family.draw`'s rule, `ml10_tasks.py`); its vector lives in
  the env state. Episodes of 500 steps, never terminated early.

A `Family` reads the simulator through field names that `mujoco.MjData` and `mjx.Data` share (`xpos`,
`xquat`, `site_xpos`, `site_xmat`, `geom_xpos`, `geom_xmat` (reshaped to 3 x 3), `qpos`, `qvel`) and the ids of
`Ids`, so its `constants` and `reward` run on native Meta-World's own data in the tests.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from hyperjax_envs.metaworld import contacts, scene
from hyperjax_envs.mujoco import base  # noqa: F401  (CPU Cholesky lowering for MJX)
from mujoco import mjx

OBS_HAND_LOW = np.array([-0.525, 0.348, -0.0525], np.float32)
OBS_HAND_HIGH = np.array([0.525, 1.025, 0.7], np.float32)
ACTION_SCALE = 0.01
N_OBJECT_OBS = 14


class Ids(NamedTuple):
    """Indices of a model's named elements: `body["hand"]`, `site["goal"]`, `geom["handle"]`, and each
    joint's first `qpos` and `dof` address."""

    body: dict
    site: dict
    geom: dict
    qpos: dict
    dof: dict

    @staticmethod
    def of(m: mujoco.MjModel) -> Ids:
        def named(n, obj):
            return {obj(i).name: i for i in range(n) if obj(i).name}

        joints = named(m.njnt, m.joint)
        return Ids(named(m.nbody, m.body), named(m.nsite, m.site), named(m.ngeom, m.geom),
                   {k: int(m.jnt_qposadr[i]) for k, i in joints.items()},
                   {k: int(m.jnt_dofadr[i]) for k, i in joints.items()})


def tcp_center(d, ids: Ids):
    """The midpoint of the two fingertip sites (Meta-World's `tcp_center`)."""
    return (d.site_xpos[ids.site["rightEndEffector"]] + d.site_xpos[ids.site["leftEndEffector"]]) / 2.0


def pads(d, ids: Ids):
    """(2, 3) the left and right finger pads' positions (Meta-World's `get_body_com("leftpad")`, ...)."""
    return jnp.stack([d.xpos[ids.body["leftpad"]], d.xpos[ids.body["rightpad"]]])


def geom_quat(d, geom_id: int):
    """(4,) the geom frame's quaternion (x, y, z, w) as scipy's `Rotation.from_matrix(...).as_quat()`."""
    return quat_from_matrix(jnp.reshape(d.geom_xmat[geom_id], (3, 3)))


def quat_from_matrix(m: jax.Array) -> jax.Array:
    """(3, 3) rotation matrix -> (4,) unit quaternion (x, y, z, w), with scipy's
    `Rotation.from_matrix(m).as_quat()` branch choice and sign."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    decision = jnp.stack([m[0, 0], m[1, 1], m[2, 2], tr])
    cands = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        q = [None] * 4
        q[i] = 1.0 - tr + 2.0 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
        cands.append(jnp.stack(q))
    cands.append(jnp.stack([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + tr]))
    q = jnp.stack(cands)[jnp.argmax(decision)]
    return q / jnp.linalg.norm(q)


class Placement(NamedTuple):
    """What `Family.place` sets at reset: joint positions and velocities, and the model's body positions."""

    qpos: Any  # (nq,)
    qvel: Any  # (nv,)
    body_pos: Any  # (nbody, 3)


@dataclass(frozen=True)
class Family:
    """One Meta-World v2 task class. Subclasses set the class variables and implement the four methods
    `place`, `objects`, `constants` and `reward` (and may override `model` and `draw`);
    `vec` is the task's vector (the class's `_random_reset_space` draw), `k` the dict `constants` returns,
    `init_tcp` the fingertips' midpoint after the hand reset."""

    name: ClassVar[str]  # metaworld's env name, e.g. "reach-v3"
    scene: ClassVar[str]  # the MJCF under metaworld/assets/sawyer_xyz/
    low: ClassVar[tuple]  # the task vector's box (`_random_reset_space`)
    high: ClassVar[tuple]
    hand_init: ClassVar[tuple] = (0.0, 0.6, 0.2)
    hand_low: ClassVar[tuple] = (-0.5, 0.40, 0.05)  # the mocap's box
    hand_high: ClassVar[tuple] = (0.5, 1.0, 0.5)
    reset_kinematics: ClassVar[bool] = True  # native reset's last act is a kinematics pass (`set_state`)

    @property
    def hand_contacts(self) -> bool:
        """Whether the hand (`right_hand`, its mesh) touched anything in the class's native census."""
        return any(scene.HAND_BODY in pair for pair in contacts.TOUCHING.get(self.name, ()))

    def model(self, hand_mesh_collision: bool, iterations: int, ls_iterations: int) -> mujoco.MjModel:
        """The class's MJX-collidable scene (default `scene.mjx_scene`'s, colliding only the body pairs that
        touched in native Meta-World, `contacts.TOUCHING`); with `hand_mesh_collision` the hand mesh collides too
        where it touched there (`hand_contacts`), on a hull capped at `scene.HAND_HULL_VERTICES` (off by default:
        its GPU cost is not measured; BENCHMARKS.md, ML10's replays). Read-only."""
        return scene.mjx_scene(self.scene, hand_mesh_collision=hand_mesh_collision and self.hand_contacts,
                               iterations=iterations, ls_iterations=ls_iterations,
                               touching=contacts.TOUCHING.get(self.name), hand_hull_vertices=scene.HAND_HULL_VERTICES)

    def draw(self, rng: np.random.RandomState) -> np.ndarray:
        """One `reset_model`'s draws of the task vector from `rng` (Meta-World's global NumPy generator);
        classes that redraw until a condition holds override it."""
        return rng.uniform(self.low, self.high, size=len(self.low))

    def place(self, p: Placement, vec, ids: Ids) -> Placement:
        raise NotImplementedError

    def objects(self, d, ids: Ids):
        """(14,) the observation's object entries: (position, quaternion) pairs, zero-padded."""
        raise NotImplementedError

    def constants(self, d, vec, ids: Ids, init_tcp) -> dict:
        """What the reward needs of this reset (object and target positions, margins), read from the data
        right after the placement's kinematics."""
        raise NotImplementedError

    def reward(self, d, obs, action, k: dict, ids: Ids, init_tcp):
        """(reward, success) of the step whose data is `d` and (clipped) observation `obs`; `action` unclipped."""
        raise NotImplementedError


def pad_objects(*parts) -> jax.Array:
    flat = jnp.concatenate([jnp.ravel(jnp.asarray(x, jnp.float32)) for x in parts])
    return jnp.concatenate([flat, jnp.zeros(N_OBJECT_OBS - flat.shape[0], jnp.float32)])


class SawyerTask(NamedTuple):
    index: jax.Array  # () int32, which of the class's task vectors
    vec: jax.Array  # (len(Family.low),) the task vector


class SawyerState(NamedTuple):
    qpos: jax.Array
    qvel: jax.Array
    qacc_warmstart: jax.Array
    mocap_pos: jax.Array  # (3,)
    body_pos: jax.Array  # (nbody, 3) the model's body positions for this task
    prev_obs: jax.Array  # (18,) last step's frame, for frame stacking
    constants: dict  # Family.constants of this reset
    success: jax.Array  # () bool, info["success"] of the last step (False after reset)
    task: SawyerTask


class Compiled(NamedTuple):
    mj: mujoco.MjModel  # the MJX-collidable scene (native MuJoCo model)
    mx: mjx.Model
    data0: mjx.Data
    qpos0: np.ndarray  # hand-reset state, float32
    qvel0: np.ndarray
    qpos_stale: np.ndarray  # the state before the hand reset's last MuJoCo step (its kinematics' state)
    warm0: np.ndarray
    mocap0: np.ndarray
    init_tcp: np.ndarray  # (3,) the fingertips' midpoint after the hand reset (Meta-World's init_tcp)
    ids: Ids


@functools.cache
def compiled(family: Family, hand_mesh_collision: bool, iterations: int, ls_iterations: int) -> Compiled:
    m = family.model(hand_mesh_collision, iterations, ls_iterations)
    d = scene.hand_reset(m, np.array(family.hand_init))
    before_last = scene.hand_reset(m, np.array(family.hand_init), scene.HAND_RESET_STEPS * scene.FRAME_SKIP - 1)
    ids = Ids.of(m)
    init_tcp = np.array(tcp_center(d, ids))
    with jax.ensure_compile_time_eval():
        mx = mjx.put_model(m, impl="jax")
        data0 = mjx.make_data(mx)
        quat = scene.MOCAP_QUAT / np.linalg.norm(scene.MOCAP_QUAT)
        data0 = data0.replace(mocap_quat=jnp.asarray(quat[None], jnp.float32))
    f32 = lambda x: np.array(x, np.float32)  # noqa: E731
    return Compiled(m, mx, data0, f32(d.qpos), f32(d.qvel), f32(before_last.qpos), f32(d.qacc_warmstart),
                    f32(d.mocap_pos[0]), f32(init_tcp), ids)


@dataclass(frozen=True)
class Sawyer:
    """The MJX env of one task class (`family`) over a fixed list of its task vectors (`vectors`, a tuple of
    tuples so that the env stays hashable)."""

    family: Family
    vectors: tuple
    episode_length: int = 500
    episodes_per_trial: int = 2
    hand_mesh_collision: bool = False
    iterations: int = 50
    ls_iterations: int = 50

    obs_dim: int = 39
    action_dim: int = 4
    discrete: bool = False

    @property
    def compiled(self) -> Compiled:
        return compiled(self.family, self.hand_mesh_collision, self.iterations, self.ls_iterations)

    @property
    def dt(self) -> float:
        """Seconds per env step (Meta-World's `frame_skip` physics steps)."""
        return float(self.compiled.mj.opt.timestep) * scene.FRAME_SKIP

    def task(self, index) -> SawyerTask:
        return SawyerTask(jnp.asarray(index, jnp.int32), jnp.asarray(self.vectors, jnp.float32)[index])

    def sample_task(self, key: jax.Array) -> SawyerTask:
        return self.task(jax.random.randint(key, (), 0, len(self.vectors)))

    def _frame(self, d) -> jax.Array:
        """(18,) [hand xyz, gripper opening, the family's 14 object entries] of Data's kinematics."""
        ids = self.compiled.ids
        hand = d.xpos[ids.body["hand"]]
        opening = jnp.linalg.norm(d.xpos[ids.body["rightclaw"]] - d.xpos[ids.body["leftclaw"]]) / 0.1
        return jnp.concatenate([hand, jnp.clip(opening, 0.0, 1.0)[None], self.family.objects(d, ids)])

    @staticmethod
    def _obs(frame: jax.Array, prev: jax.Array) -> jax.Array:
        def clip(f):
            return f.at[:3].set(jnp.clip(f[:3], OBS_HAND_LOW, OBS_HAND_HIGH)).at[3].set(jnp.clip(f[3], -1.0, 1.0))

        return jnp.concatenate([clip(frame), clip(prev), jnp.zeros(3, frame.dtype)])

    def _model(self, body_pos) -> mjx.Model:
        return self.compiled.mx.replace(body_pos=body_pos)

    def reset(self, key: jax.Array, task: SawyerTask):
        del key  # Meta-World's reset is deterministic given the task
        c = self.compiled
        placed = self.family.place(Placement(jnp.asarray(c.qpos0), jnp.asarray(c.qvel0), c.mx.body_pos), task.vec,
                                   c.ids)
        qpos_seen = placed.qpos if self.family.reset_kinematics else jnp.asarray(c.qpos_stale)
        d = mjx.kinematics(self._model(placed.body_pos),
                           c.data0.replace(qpos=qpos_seen, qvel=placed.qvel, mocap_pos=jnp.asarray(c.mocap0)[None]))
        frame = self._frame(d)
        constants = self.family.constants(d, task.vec, c.ids, jnp.asarray(c.init_tcp))
        state = SawyerState(placed.qpos, placed.qvel, jnp.asarray(c.warm0), jnp.asarray(c.mocap0), placed.body_pos,
                            frame, constants, jnp.bool_(False), task)
        return state, self._obs(frame, frame)

    def step(self, key: jax.Array, state: SawyerState, action: jax.Array):
        del key
        c = self.compiled
        action = action.astype(jnp.float32)
        a = jnp.clip(action, -1.0, 1.0)
        mocap = jnp.clip(state.mocap_pos + a[:3] * ACTION_SCALE, np.array(self.family.hand_low, np.float32),
                         np.array(self.family.hand_high, np.float32))
        mx = self._model(state.body_pos)
        d = c.data0.replace(qpos=state.qpos, qvel=state.qvel, qacc_warmstart=state.qacc_warmstart,
                            mocap_pos=mocap[None], ctrl=jnp.stack([a[3], -a[3]]))
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d, None, length=scene.FRAME_SKIP)
        d = mjx.kinematics(mx, d)
        frame = self._frame(d)
        obs = self._obs(frame, state.prev_obs)
        reward, success = self.family.reward(d, obs, action, state.constants, c.ids, jnp.asarray(c.init_tcp))
        new = state._replace(qpos=d.qpos, qvel=d.qvel, qacc_warmstart=d.qacc_warmstart, mocap_pos=mocap,
                             prev_obs=frame, success=jnp.asarray(success, bool))
        return new, obs, jnp.asarray(reward, jnp.float32), jnp.bool_(False)

    def success(self, state: SawyerState) -> jax.Array:
        """() bool: Meta-World's `info["success"]` of the step that produced `state`."""
        return state.success
