"""Ant-Dir (SPEC section 3): walk in the direction of a task angle in {-1, +1} radians.

As VariBAD's `AntDirEnv`, including its quirk: the sampled "direction" -1.0 / +1.0 is used as an
*angle* in radians, so the goal directions are (cos 1, +-sin 1), not forward/backward. Set
`forward_backward=True` for the intended x-axis fwd/bwd task (angle 0 or pi).

* model (`model="reference"`): gym's ant.xml (RK4, timestep 0.01, every geom collides with the floor,
  margin 0.01), frame_skip 5, dt = 0.05 s; `model="brax"`: brax's copy (Euler, only four added foot
  spheres collide) with brax's fast solver setting (see `base`);
* reward: (torso_xy_after - torso_xy_before) / dt . (cos angle, sin angle) - 0.5 ||a||^2 (a the raw,
  unclipped action, as VariBAD's env receives it)
  - 0.5e-3 * sum(clip(cfrc_ext, -1, 1)^2) + 1, with torso_xy = xpos['torso'][:2] read after
  mj_step as gym/mujoco-py does (the forward pass at the start of the last substep) and cfrc_ext
  the contact forces of that forward pass (`mjx.rne_postconstraint`, what MuJoCo 1.5 computed);
* observation (27): qpos[2:] (13), qvel (14) (VariBAD's AntEnv, not gym's 111-d obs);
* termination: unless all of qpos, qvel are finite and 0.2 <= torso z (qpos[2]) <= 1.0;
* reset: qpos0 + U(-0.1, 0.1) (quaternion not renormalised, as gym), qvel 0.1 * N(0, 1).

Actions: any real vector; the simulator sees it clipped to the ctrlrange [-1, 1]. Solver settings:
`base.PHYSICS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from hyperjax_envs.mujoco import base


class AntDirTask(NamedTuple):
    angle: jax.Array  # () float32, goal direction angle in radians


@dataclass(frozen=True)
class AntDir(base.MjxTask):
    robot = "ant"
    episode_length: int = 200
    episodes_per_trial: int = 2
    frame_skip: int = 5
    forward_backward: bool = False  # False: VariBAD's angle in {-1, +1} rad; True: angle in {0, pi}
    ctrl_cost_weight: float = 0.5
    contact_cost_weight: float = 0.5e-3
    healthy_reward: float = 1.0
    healthy_z_range: tuple[float, float] = (0.2, 1.0)
    reset_noise_scale: float = 0.1

    obs_dim: int = 27
    action_dim: int = 8
    discrete: bool = False

    def sample_task(self, key: jax.Array) -> AntDirTask:
        sign = jnp.where(jax.random.bernoulli(key), 1.0, -1.0)
        angle = jnp.where(sign > 0, 0.0, jnp.pi) if self.forward_backward else sign
        return AntDirTask(jnp.asarray(angle, jnp.float32))

    @staticmethod
    def _obs(qpos, qvel) -> jax.Array:
        return jnp.concatenate([qpos[2:], qvel]).astype(jnp.float32)

    def reset(self, key: jax.Array, task: AntDirTask):
        c = self.compiled
        qpos, qvel = base.reset_qpos_qvel(key, c.qpos0, c.mj.nv, self.reset_noise_scale, "normal")
        # the torso carries the free joint: its xpos is qpos[0:3] exactly, no kinematics needed
        return base.new_state(qpos, qvel, c.mj.nv, qpos[:2], task), self._obs(qpos, qvel)

    def step(self, key: jax.Array, state: base.MjxState, action: jax.Array):
        del key
        c = self.compiled
        a = base.ctrl_of(c, action)  # ctrlrange [-1, 1]: the raw action itself
        d = base.simulate(c.mx, c.data0, state, a, self.frame_skip)
        track = d.xpos[1, :2]
        direction = jnp.stack([jnp.cos(state.task.angle), jnp.sin(state.task.angle)])
        forward = jnp.dot((track - state.track) / self.dt, direction)
        contact = jnp.sum(jnp.square(jnp.clip(base.cfrc_ext(c.mx, d), -1.0, 1.0)))
        reward = (
            forward - self.ctrl_cost_weight * jnp.sum(a * a) - self.contact_cost_weight * contact + self.healthy_reward
        )
        z = d.qpos[2]
        lo, hi = self.healthy_z_range
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        terminated = ~(finite & (z >= lo) & (z <= hi))
        new = base.from_data(d, track, state.task)
        return new, self._obs(d.qpos, d.qvel), reward.astype(jnp.float32), terminated
