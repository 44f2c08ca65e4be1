"""Cheetah-Dir (SPEC section 3): run forward or backward, direction in {-1, +1}.

As VariBAD's `HalfCheetahDirEnv` (gym HalfCheetah-v2 dynamics):

* model (`model="reference"`): gym's half_cheetah.xml (Euler, timestep 0.01, every body part can touch
  the floor), frame_skip 5, dt = 0.05 s; `model="brax"`: brax's copy (torso and shins cannot touch
  the floor) with brax's solver setting (see `base`);
* reward: direction * (x_after - x_before) / dt - 0.05 * ||a||^2, x = qpos[0] (root slide joint),
  a the raw (unclipped) action;
* observation (20): qpos[1:] (8), qvel (9), torso body position xpos['torso'] (3) — VariBAD's
  HalfCheetahEnv appends `get_body_com("torso")` (which is xpos, read after mj_step, i.e. from the
  forward pass at the start of the last substep). `include_torso_pos=False` gives gym's 17-d obs;
* no termination; reset: qpos0 + U(-0.1, 0.1), qvel 0.1 * N(0, 1) (gym);
* task: direction = +1 or -1 with probability 1/2 each.

Actions: any real vector; the simulator sees it clipped to the ctrlrange [-1, 1]. Solver settings:
`base.PHYSICS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from hyperjax_envs.mujoco import base
from mujoco import mjx

TORSO = 1  # body id of the torso in half_cheetah.xml


class CheetahDirTask(NamedTuple):
    direction: jax.Array  # () float32, +1 forward / -1 backward


@dataclass(frozen=True)
class CheetahDir(base.MjxTask):
    robot = "half_cheetah"
    episode_length: int = 200
    episodes_per_trial: int = 2
    frame_skip: int = 5
    ctrl_cost_weight: float = 0.05
    reset_noise_scale: float = 0.1
    include_torso_pos: bool = True

    action_dim: int = 6
    discrete: bool = False

    @property
    def obs_dim(self) -> int:
        return 20 if self.include_torso_pos else 17

    def sample_task(self, key: jax.Array) -> CheetahDirTask:
        return CheetahDirTask(jnp.where(jax.random.bernoulli(key), 1.0, -1.0).astype(jnp.float32))

    def _obs(self, qpos, qvel, torso_pos) -> jax.Array:
        parts = [qpos[1:], qvel] + ([torso_pos] if self.include_torso_pos else [])
        return jnp.concatenate(parts).astype(jnp.float32)

    def reset(self, key: jax.Array, task: CheetahDirTask):
        c = self.compiled
        qpos, qvel = base.reset_qpos_qvel(key, c.qpos0, c.mj.nv, self.reset_noise_scale, "normal")
        torso = jnp.zeros(3, jnp.float32)
        if self.include_torso_pos:  # kinematics only: no contact or solver work at reset
            torso = mjx.kinematics(c.mx, c.data0.replace(qpos=qpos)).xpos[TORSO]
        return base.new_state(qpos, qvel, c.mj.nv, jnp.zeros(2, jnp.float32), task), self._obs(qpos, qvel, torso)

    def step(self, key: jax.Array, state: base.MjxState, action: jax.Array):
        del key
        c = self.compiled
        a = base.ctrl_of(c, action)  # ctrlrange [-1, 1]: the raw action itself
        d = base.simulate(c.mx, c.data0, state, a, self.frame_skip)
        velocity = (d.qpos[0] - state.qpos[0]) / self.dt
        reward = state.task.direction * velocity - self.ctrl_cost_weight * jnp.sum(a * a)
        new = base.from_data(d, state.track, state.task)
        return new, self._obs(d.qpos, d.qvel, d.xpos[TORSO]), reward.astype(jnp.float32), jnp.bool_(False)
