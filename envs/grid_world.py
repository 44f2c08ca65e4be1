"""Grid-World of VariBAD / the hypernetwork paper (SPEC section 3).

5x5 grid, the agent starts at (0, 0); the goal is any cell except (0,0), (0,1), (1,0), (1,1):
21 goals, uniformly sampled per task. Actions: 0 noop, 1 up, 2 right, 3 down, 4 left (moves
off the grid are clipped). Reward +1 when the step ends on the goal, -0.1 otherwise; reaching
the goal does not end the episode. Episodes last 15 steps; a trial has 4 of them. The
observation is the agent's cell (x, y) as floats.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


def goal_cells(size: int = 5) -> np.ndarray:
    """All admissible goals, (n_goals, 2) int: every cell but the 2x2 block at the start."""
    cells = [(x, y) for x in range(size) for y in range(size) if not (x < 2 and y < 2)]
    return np.asarray(cells, dtype=np.int32)


# (dx, dy) per action: noop, up, right, down, left
MOVES = np.asarray([[0, 0], [0, 1], [1, 0], [0, -1], [-1, 0]], dtype=np.int32)


class GridTask(NamedTuple):
    goal: jax.Array  # (2,) int32


class GridState(NamedTuple):
    pos: jax.Array  # (2,) int32
    task: GridTask


@dataclass(frozen=True)
class GridWorld:
    size: int = 5
    episode_length: int = 15
    episodes_per_trial: int = 4
    goal_reward: float = 1.0
    step_penalty: float = -0.1

    obs_dim: int = 2
    action_dim: int = 5
    discrete: bool = True

    def sample_task(self, key: jax.Array) -> GridTask:
        goals = jnp.asarray(goal_cells(self.size))
        return GridTask(goal=goals[jax.random.randint(key, (), 0, goals.shape[0])])

    def reset(self, key: jax.Array, task: GridTask) -> tuple[GridState, jax.Array]:
        del key
        pos = jnp.zeros(2, jnp.int32)
        return GridState(pos, task), pos.astype(jnp.float32)

    def step(self, key, state: GridState, action):
        del key
        pos = jnp.clip(state.pos + jnp.asarray(MOVES)[action], 0, self.size - 1)
        on_goal = jnp.all(pos == state.task.goal)
        reward = jnp.where(on_goal, self.goal_reward, self.step_penalty).astype(jnp.float32)
        return GridState(pos, state.task), pos.astype(jnp.float32), reward, jnp.bool_(False)
