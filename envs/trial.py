"""Meta-episodes: N episodes of one task (a *trial*), as pure jittable functions.

The trial wrapper owns time: it counts steps, ends an episode at the env's `episode_length`
or when the env terminates, auto-resets the env within the same task, and only when the N-th
episode ends does it resample the task (the trial boundary, `done=True`). With N > 1 the
"episode just ended" flag is appended to the observation, as in VariBAD.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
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
            success=self.env.success(env_state) if hasattr(self.env, "success") else jnp.bool_(False),
        )
        return new_state, step
