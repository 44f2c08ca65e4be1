"""Walker with random physical parameters (SPEC section 3; VariBAD's `Walker2DRandParamsEnv`).

Task: for every element of the model arrays body_mass (nbody,), body_inertia (nbody, 3),
geom_friction (ngeom, 3) and dof_damping (nv,), an independent u ~ U(-3, 3); the task's value is
default * 1.5^u (mass, inertia, friction) or default * 1.3^u (damping), as VariBAD's
`RandomEnv.sample_tasks` (which also draws multipliers for the world body and the floor geom; the
world body's mass and inertia are 0, so those stay 0). The task pytree holds these per-env copies
of the four fields; `step` substitutes them into the shared `mjx.Model` (`Model.replace`), so a
vmapped batch simulates a different model per env with one compiled program and a task change
never recompiles. As in the reference (which sets `model.body_mass` etc. without `mj_setConst`),
derived constants such as `body_invweight0` / `dof_invweight0` keep their default-model values.

* model (`model="reference"`): VariBAD's rand_param_envs walker2d.xml converted to local
  coordinates (assets/PROVENANCE.md): RK4, timestep 0.004, frame_skip 4, dt = 0.016 s (VariBAD
  passes 5 to `RandomEnv.__init__`, which ignores it and calls `MujocoEnv.__init__(file, 4)`).
  `model="brax"`: brax's copy of gym-v2's walker2d.xml (Euler, timestep 0.002, dt = 0.008 s, half
  the time per step) with brax's solver setting;
* reward: (x_after - x_before) / dt + 1 - 1e-3 ||a||^2, x = qpos[0], a the raw (unclipped) action;
* observation (17): qpos[1:] (8), clip(qvel, -10, 10) (9), in gym's qpos convention (qpos[1] =
  torso height). brax's XML dropped the rootz joint's `ref="1.25"`, so there qpos[1] = torso
  height - 1.25; `height_offset` (derived from the model: 0 for the reference, 1.25 for brax's)
  adds it back;
* termination: unless 0.8 < height < 2.0 and -1 < angle < 1, (height, angle) = gym's qpos[1:3];
* reset: qpos0 + U(-0.005, 0.005), qvel U(-0.005, 0.005).

Actions: any real vector; the simulator sees it clipped to the ctrlrange [-1, 1]. Solver settings:
`base.PHYSICS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from hyperjax_envs.mujoco import base

RANDOMISED = ("body_mass", "body_inertia", "geom_friction", "dof_damping")


class WalkerParamsTask(NamedTuple):
    body_mass: jax.Array  # (nbody,)
    body_inertia: jax.Array  # (nbody, 3)
    geom_friction: jax.Array  # (ngeom, 3)
    dof_damping: jax.Array  # (nv,)


@dataclass(frozen=True)
class WalkerParams(base.MjxTask):
    robot = "walker2d"
    episode_length: int = 200
    episodes_per_trial: int = 2
    frame_skip: int = 4
    log_scale_limit: float = 3.0
    mass_base: float = 1.5  # body_mass, body_inertia, geom_friction multipliers: mass_base ** u
    damping_base: float = 1.3  # dof_damping multipliers: damping_base ** u
    ctrl_cost_weight: float = 1e-3
    healthy_reward: float = 1.0
    healthy_z_range: tuple[float, float] = (0.8, 2.0)
    healthy_angle_range: tuple[float, float] = (-1.0, 1.0)
    reset_noise_scale: float = 5e-3

    obs_dim: int = 17
    action_dim: int = 6
    discrete: bool = False

    def default_task(self) -> WalkerParamsTask:
        """The unmodified model's values (all multipliers 1)."""
        m = self.compiled.mj
        return WalkerParamsTask(*(jnp.asarray(np.asarray(getattr(m, f)), jnp.float32) for f in RANDOMISED))

    def sample_task(self, key: jax.Array) -> WalkerParamsTask:
        default = self.default_task()
        bases = (self.mass_base, self.mass_base, self.mass_base, self.damping_base)
        keys = jax.random.split(key, len(RANDOMISED))
        lim = self.log_scale_limit
        return WalkerParamsTask(
            *(
                x * jnp.float32(b) ** jax.random.uniform(k, x.shape, jnp.float32, -lim, lim)
                for x, b, k in zip(default, bases, keys, strict=True)
            )
        )

    def task_model(self, task: WalkerParamsTask):
        """The shared mjx.Model with this task's four arrays substituted (no recompilation)."""
        return self.compiled.mx.replace(**task._asdict())

    @property
    def height_offset(self) -> float:
        """gym's qpos[1] (torso height) minus this model's qpos[1]: 0 for the reference, 1.25 for brax's XML."""
        m = self.compiled.mj
        return float(m.body_pos[1, 2] - m.qpos0[1])

    def _obs(self, qpos, qvel) -> jax.Array:
        pos = qpos[1:].at[0].add(self.height_offset)
        return jnp.concatenate([pos, jnp.clip(qvel, -10.0, 10.0)]).astype(jnp.float32)

    def reset(self, key: jax.Array, task: WalkerParamsTask):
        c = self.compiled
        qpos, qvel = base.reset_qpos_qvel(key, c.qpos0, c.mj.nv, self.reset_noise_scale, "uniform")
        return base.new_state(qpos, qvel, c.mj.nv, jnp.zeros(2, jnp.float32), task), self._obs(qpos, qvel)

    def step(self, key: jax.Array, state: base.MjxState, action: jax.Array):
        del key
        c = self.compiled
        a = base.ctrl_of(c, action)  # ctrlrange [-1, 1]: the raw action itself
        d = base.simulate(self.task_model(state.task), c.data0, state, a, self.frame_skip)
        velocity = (d.qpos[0] - state.qpos[0]) / self.dt
        reward = velocity + self.healthy_reward - self.ctrl_cost_weight * jnp.sum(a * a)
        height, angle = d.qpos[1] + self.height_offset, d.qpos[2]
        (zlo, zhi), (alo, ahi) = self.healthy_z_range, self.healthy_angle_range
        healthy = (height > zlo) & (height < zhi) & (angle > alo) & (angle < ahi)
        new = base.from_data(d, state.track, state.task)
        return new, self._obs(d.qpos, d.qvel), reward.astype(jnp.float32), ~healthy
