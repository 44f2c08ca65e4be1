"""The environment interface every task distribution implements.

An `Env` is a frozen dataclass of static settings (hashable, so it can close over a jitted
function). Its three methods are pure:

    sample_task(key)                -> task          a pytree of task parameters
    reset(key, task)                -> (state, obs)  state holds the task as data
    step(key, state, action)        -> (state, obs, reward, terminated)

A task with a success criterion (Meta-World) also has `success(state) -> () bool`, and may take a `split`
field ("train" | "test") choosing its training or held-out task variations. `step` never resets and knows
nothing about time limits: the `Trial` wrapper counts steps,
ends episodes at `episode_length` (or when `terminated`), auto-resets, and resamples the task
only at trial boundaries. Shapes: obs `(obs_dim,)`, action `()` int32 when `discrete`, else
`(action_dim,)` float32 in [-1, 1]; reward and terminated are scalars.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import jax


class TimeStep(NamedTuple):
    """What `Trial.step` returns for one environment (batch axes in front when vmapped)."""

    obs: jax.Array  # (obs_dim [+1],) observation the agent acts on next (after any auto-reset)
    reward: jax.Array  # () reward of this transition
    done: jax.Array  # () bool, the trial (meta-episode) ended: the task is resampled
    episode_done: jax.Array  # () bool, an episode ended (time limit or termination)
    next_obs: jax.Array  # (obs_dim [+1],) the state this transition really reached (before reset)
    success: jax.Array  # () bool, the task's success criterion in that state (False for tasks without one)


class Env(Protocol):
    obs_dim: int
    action_dim: int  # number of discrete actions, or the continuous action dimension
    discrete: bool
    episode_length: int
    episodes_per_trial: int  # the paper's default N for this task

    def sample_task(self, key: jax.Array) -> Any: ...

    def reset(self, key: jax.Array, task: Any) -> tuple[Any, jax.Array]: ...

    def step(self, key: jax.Array, state: Any, action: jax.Array) -> tuple[Any, jax.Array, jax.Array, jax.Array]: ...
