"""Point-Goal: a point on the plane must find a goal on the upper half of the unit circle.

A meta-task distribution written to hyperjax's `Env` protocol (envs/core.py), outside the project's
`envs/` package: the task is the goal's angle, drawn uniformly from [0, pi]; the agent sees only its own
position, so it must search along the half circle in its first episode and go straight to the goal in the
next ones. The reward is dense, minus the distance to the goal. (The task family is the "point robot"
navigation task common in meta-RL papers; this is our own small JAX version.)

Plug it in by name: `hyperjax_envs.registry.make("meta_env.point_goal:PointGoal")`, or
`Config(env="meta_env.point_goal:PointGoal")`, with `examples/` on the Python path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp


class GoalTask(NamedTuple):
    goal: jax.Array  # (2,) float32, on the upper unit half circle


class PointState(NamedTuple):
    pos: jax.Array  # (2,) float32
    task: GoalTask


@dataclass(frozen=True)
class PointGoal:
    """`step_size` is how far a full action moves the point; positions stay in [-bound, bound]^2."""

    episode_length: int = 20
    episodes_per_trial: int = 2
    step_size: float = 0.1
    bound: float = 2.0

    obs_dim: int = 2
    action_dim: int = 2
    discrete: bool = False

    def sample_task(self, key: jax.Array) -> GoalTask:
        angle = jax.random.uniform(key, (), minval=0.0, maxval=jnp.pi)
        return GoalTask(goal=jnp.stack([jnp.cos(angle), jnp.sin(angle)]).astype(jnp.float32))

    def reset(self, key: jax.Array, task: GoalTask) -> tuple[PointState, jax.Array]:
        del key
        pos = jnp.zeros(2, jnp.float32)
        return PointState(pos, task), pos

    def step(self, key: jax.Array, state: PointState, action: jax.Array):
        """-> (state, obs (2,), reward (), terminated ()); actions are clipped to [-1, 1]."""
        del key
        move = self.step_size * jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
        pos = jnp.clip(state.pos + move, -self.bound, self.bound)
        reward = -jnp.linalg.norm(pos - state.task.goal)
        return PointState(pos, state.task), pos, reward, jnp.bool_(False)
