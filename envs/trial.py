"""Meta-episodes: N episodes of one task (a *trial*), as pure jittable functions.

The trial wrapper owns time: it counts steps, ends an episode at the env's `episode_length`
or when the env terminates, auto-resets the env within the same task, and only when the N-th
episode ends does it resample the task (the trial boundary, `done=True`). With N > 1 the
"episode just ended" flag is appended to the observation, as in VariBAD.

The trainer acts on a batch of trials through `reset_batch` / `step_batch`: a `Trial` vmaps its
single-trial functions; a `MixtureTrial` (an env with `members`, several task classes of different
simulators, e.g. Meta-World ML10) gives each member a fixed block of the batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from hyperjax_envs.core import Env, TimeStep


class TrialState(NamedTuple):
    env_state: Any
    task: Any
    episode: jax.Array  # () int32, index of the current episode within the trial
    t: jax.Array  # () int32, steps taken in the current episode
    key: jax.Array  # the env's own randomness (resets, task draws, stochastic dynamics)


@dataclass(frozen=True)
class Trial:
    env: Env
    episodes_per_trial: int | None = None  # None: the env's paper default

    @property
    def n_episodes(self) -> int:
        return self.env.episodes_per_trial if self.episodes_per_trial is None else self.episodes_per_trial

    @property
    def obs_dim(self) -> int:
        return self.env.obs_dim + (1 if self.n_episodes > 1 else 0)

    @property
    def action_dim(self) -> int:
        return self.env.action_dim

    @property
    def discrete(self) -> bool:
        return self.env.discrete

    @property
    def max_trial_length(self) -> int:
        return self.n_episodes * self.env.episode_length

    @property
    def has_success(self) -> bool:
        """Whether the task has a success criterion (`Env.success`)."""
        return hasattr(self.env, "success")

    def _obs(self, obs: jax.Array, episode_done: jax.Array) -> jax.Array:
        if self.n_episodes > 1:
            obs = jnp.concatenate([obs, episode_done.astype(obs.dtype)[None]])
        return obs

    def reset(self, key: jax.Array, task: Any = None) -> tuple[TrialState, jax.Array]:
        """Start a trial; `task=None` draws one from the task distribution."""
        key, k_task, k_reset = jax.random.split(key, 3)
        if task is None:
            task = self.env.sample_task(k_task)
        env_state, obs = self.env.reset(k_reset, task)
        state = TrialState(env_state, task, jnp.int32(0), jnp.int32(0), key)
        return state, self._obs(obs, jnp.bool_(False))

    def reset_batch(self, keys: jax.Array, tasks: Any = None):
        """`len(keys)` fresh trials (of `tasks`, leaves `(n, ...)`, or of tasks drawn) -> (states, obs (n, ...))."""
        return jax.vmap(self.reset)(keys) if tasks is None else jax.vmap(self.reset)(keys, tasks)

    def step_batch(self, states, actions: jax.Array, resample_task: bool = True):
        """Every trial of `states` one step -> (states, TimeStep with leaves `(n, ...)`)."""
        return jax.vmap(lambda s, a: self.step(s, a, resample_task))(states, actions)

    def step(self, state: TrialState, action: jax.Array, resample_task: bool = True) -> tuple[TrialState, TimeStep]:
        key, k_step, k_task, k_reset = jax.random.split(state.key, 4)
        env_state, obs, reward, terminated = self.env.step(k_step, state.env_state, action)
        t = state.t + 1
        episode_done = terminated | (t >= self.env.episode_length)
        trial_done = episode_done & (state.episode + 1 >= self.n_episodes)

        if resample_task:
            new_task = jax.lax.cond(trial_done, self.env.sample_task, lambda _: state.task, k_task)
        else:
            new_task = state.task
        reset_state, reset_obs = self.env.reset(k_reset, new_task)
        next_env_state = jax.tree.map(lambda r, s: jnp.where(episode_done, r, s), reset_state, env_state)
        next_obs_for_agent = jnp.where(episode_done, reset_obs, obs)
        episode = jnp.where(trial_done, 0, state.episode + episode_done.astype(jnp.int32))

        new_state = TrialState(next_env_state, new_task, episode, jnp.where(episode_done, 0, t), key)
        step = TimeStep(
            obs=self._obs(next_obs_for_agent, episode_done & ~trial_done),
            reward=reward,
            done=trial_done,
            episode_done=episode_done,
            next_obs=self._obs(obs, episode_done),
            success=self.env.success(env_state) if self.has_success else jnp.bool_(False),
        )
        return new_state, step


@dataclass(frozen=True)
class MixtureTrial(Trial):
    """Trials of an env made of several task classes (`env.members`, Envs with equal observation and action
    spaces and episode lengths) in one batch: of `n` trials, member k runs the k-th of `len(members)` contiguous
    blocks (sizes differing by at most one), each block vmapped over its own member, so that one step costs one
    simulator step per trial. The batch's state is the tuple of the members' batched `TrialState`s.

    Fixing the class of each slot, instead of drawing a class per trial, runs every class on an equal share of
    the batch (the expectation of a uniform class draw, without its variance); a class drawn per trial would
    need every class's simulator evaluated for every trial under `vmap`."""

    @property
    def has_success(self) -> bool:
        return all(hasattr(m, "success") for m in self.env.members)

    def blocks(self, n: int) -> list[int]:
        k = len(self.env.members)
        if n < k:
            raise ValueError(f"a batch of {n} trials cannot hold the {k} task classes of {type(self.env).__name__}: "
                             f"use at least {k} envs (and evaluation tasks)")
        return [n // k + (i < n % k) for i in range(k)]

    @property
    def class_names(self) -> tuple[str, ...]:
        """The classes' names, in `env.members`' order: the env's `class_names`, else `class0`, `class1`, ..."""
        return tuple(getattr(self.env, "class_names", None) or (f"class{k}" for k in range(len(self.env.members))))

    def class_means(self, x: jax.Array) -> jax.Array:
        """`x (n,)`, one value per trial of a batch of `n`, -> `(classes,)` the mean over each class's block."""
        edges = np.cumsum([0, *self.blocks(len(x))])
        return jnp.stack([x[a:b].mean() for a, b in zip(edges[:-1], edges[1:], strict=True)])

    def _members(self):
        return [Trial(m, self.n_episodes) for m in self.env.members]

    def _split(self, x: jax.Array, n: int) -> list[jax.Array]:
        edges = np.cumsum(self.blocks(n))[:-1]
        return jax.tree.map(lambda leaf: jnp.split(leaf, edges), x)

    def reset_batch(self, keys: jax.Array, tasks: Any = None):
        if tasks is not None:
            raise ValueError("a mixture of task classes draws its tasks itself; it takes no task list")
        parts = [m.reset_batch(k) for m, k in zip(self._members(), self._split(keys, len(keys)), strict=True)]
        return tuple(p[0] for p in parts), jnp.concatenate([p[1] for p in parts])

    def step_batch(self, states, actions: jax.Array, resample_task: bool = True):
        parts = [m.step_batch(s, a, resample_task)
                 for m, s, a in zip(self._members(), states, self._split(actions, len(actions)), strict=True)]
        return tuple(p[0] for p in parts), jax.tree.map(lambda *x: jnp.concatenate(x), *[p[1] for p in parts])


def trial_of(env: Env, episodes_per_trial: int | None = None) -> Trial:
    """The trial wrapper of `env`: a `MixtureTrial` for an env of several task classes (`members`)."""
    return (MixtureTrial if hasattr(env, "members") else Trial)(env, episodes_per_trial)
