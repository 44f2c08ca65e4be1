"""Humanoid-Dir (SPEC section 3): walk in a direction angle ~ U(0, 2 pi).

As VariBAD's `HumanoidDirEnv` (from PEARL; gym Humanoid-v2 dynamics and observation):

* model (`model="reference"`): gym's humanoid.xml (RK4, timestep 0.003, every geom collides, self-
  collisions included, condim 1 between body parts, margin 0.001); the XML asks for PGS with 50
  iterations, which MJX lacks, so Newton (`base.PHYSICS`); frame_skip 5, dt = 0.015 s.
  `model="brax"`: brax's copy (Euler, only the feet collide, condim 3) with brax's fast setting;
* actions (any real vector) are mapped affinely from [-1, 1] to the ctrlrange [-0.4, 0.4] (the
  reference's `action_scale`) without clipping: the control cost uses that value (VariBAD writes the
  unclipped sample into `data.ctrl`), the simulator sees it clipped to the ctrlrange;
* reward: 0.25 * (cos, sin)(angle) . (com_xy_after - com_xy_before) / opt.timestep
  - 0.1 ||ctrl||^2 - min(0.5e-6 * sum(cfrc_ext^2), 10) + 5. The centre of mass is the
  body_mass-weighted mean of `xipos` (the reference's `mass_center`), read after mj_step like
  mujoco-py (forward pass at the start of the last substep). Note the reference divides the
  displacement over a whole env step by `opt.timestep`, not dt: with frame_skip 5 that is
  1.25 * the com velocity (the same 1.25 brax's humanoid uses as `forward_reward_weight`);
* observation (376): qpos[2:] (22), qvel (23), cinert (14 x 10), cvel (14 x 6), qfrc_actuator
  (23), cfrc_ext (14 x 6), all from that forward pass; cfrc_ext by `mjx.rne_postconstraint`;
* termination: torso z (qpos[2]) < 1.0 or > 2.0;
* reset: qpos0 + U(-0.01, 0.01), qvel U(-0.01, 0.01). At reset the feet are >= 0.08 m above the
  floor (0.107 m at qpos0), so there is no contact; ctrl = 0: the reset observation therefore needs
  only kinematics + com_pos + com_vel (cinert, cvel), with qfrc_actuator = cfrc_ext = 0 exactly —
  much cheaper than a full `mjx.forward`, which matters because the trial wrapper evaluates a reset
  every step. (The tests check this against native `mj_forward` + `mj_rnePostConstraint`.)

Solver settings: `base.PHYSICS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from hyperjax_envs.mujoco import base
from mujoco import mjx


class HumanoidDirTask(NamedTuple):
    angle: jax.Array  # () float32 in [0, 2 pi)


@dataclass(frozen=True)
class HumanoidDir(base.MjxTask):
    robot = "humanoid"
    episode_length: int = 200
    episodes_per_trial: int = 2
    frame_skip: int = 5
    lin_vel_weight: float = 0.25  # per opt.timestep of displacement, as the reference
    ctrl_cost_weight: float = 0.1
    impact_cost_weight: float = 0.5e-6
    impact_cost_max: float = 10.0
    healthy_reward: float = 5.0
    healthy_z_range: tuple[float, float] = (1.0, 2.0)
    reset_noise_scale: float = 1e-2

    obs_dim: int = 376
    action_dim: int = 17
    discrete: bool = False

    def sample_task(self, key: jax.Array) -> HumanoidDirTask:
        return HumanoidDirTask(jax.random.uniform(key, (), jnp.float32, 0.0, 2.0 * jnp.pi))

    def _com_xy(self, d: mjx.Data) -> jax.Array:
        mass = self.compiled.mx.body_mass
        return (mass @ d.xipos)[:2] / jnp.sum(mass)

    @staticmethod
    def _obs(qpos, qvel, d: mjx.Data, qfrc_actuator, cfrc_ext) -> jax.Array:
        parts = [qpos[2:], qvel, d._impl.cinert.ravel(), d.cvel.ravel(), qfrc_actuator, cfrc_ext.ravel()]
        return jnp.concatenate(parts).astype(jnp.float32)

    def reset(self, key: jax.Array, task: HumanoidDirTask):
        c = self.compiled
        qpos, qvel = base.reset_qpos_qvel(key, c.qpos0, c.mj.nv, self.reset_noise_scale, "uniform")
        d = c.data0.replace(qpos=qpos, qvel=qvel)
        d = mjx.com_vel(c.mx, mjx.com_pos(c.mx, mjx.kinematics(c.mx, d)))
        # (mjx.kinematics normalises the root quaternion inside d.qpos; gym observes qpos as set)
        obs = self._obs(qpos, qvel, d, jnp.zeros(c.mj.nv, jnp.float32), jnp.zeros((c.mj.nbody, 6), jnp.float32))
        return base.new_state(qpos, qvel, c.mj.nv, self._com_xy(d), task), obs

    def step(self, key: jax.Array, state: base.MjxState, action: jax.Array):
        del key
        c = self.compiled
        ctrl = base.ctrl_of(c, action)  # unclipped: the cost's ctrl; simulate clips it
        d = base.simulate(c.mx, c.data0, state, ctrl, self.frame_skip)
        com = self._com_xy(d)
        direction = jnp.stack([jnp.cos(state.task.angle), jnp.sin(state.task.angle)])
        lin_vel = self.lin_vel_weight * jnp.dot(direction, com - state.track) / c.timestep
        cfrc = base.cfrc_ext(c.mx, d)
        impact = jnp.minimum(self.impact_cost_weight * jnp.sum(cfrc * cfrc), self.impact_cost_max)
        reward = lin_vel - self.ctrl_cost_weight * jnp.sum(ctrl * ctrl) - impact + self.healthy_reward
        z = d.qpos[2]
        lo, hi = self.healthy_z_range
        terminated = (z < lo) | (z > hi)
        new = base.from_data(d, com, state.task)
        return new, self._obs(d.qpos, d.qvel, d, d.qfrc_actuator, cfrc), reward.astype(jnp.float32), terminated
