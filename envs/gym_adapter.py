"""Any task distribution as a `gymnasium.Env` (one environment, numpy in and out).

`spaces(env_or_trial)` gives the observation and action spaces: observations are a float32 `Box`
of shape `(obs_dim,)` (a `Trial`'s obs_dim includes the appended done flag); actions are
`Discrete(action_dim)` for discrete tasks, else a float32 `Box(-1, 1, (action_dim,))` (the task
scales them to its actuators).

`GymnasiumEnv(trial_or_env, task=None, seed=0)` runs one trial per gymnasium episode: `reset`
starts a trial, `step` advances it through the `Trial` wrapper (episode ends inside the trial are
auto-reset and visible in the done flag and `info["episode_done"]`), and `terminated` is True at
the end of the trial; `truncated` is always False. On the terminating step the returned
observation is the state actually reached (the wrapper's `next_obs`), not the next trial's start.
With `task=None` every trial draws a new task from the distribution; with a fixed task every
trial uses it. Randomness: a JAX key seeded from `seed` (or from `reset(seed=...)`), split at
every reset, so runs are reproducible; gymnasium's `np_random` is seeded but not used.

The jitted reset/step are cached per (trial, fixed-task-or-not), so several adapters of the same
task compile once.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from hyperjax_envs.trial import Trial


def _as_trial(env_or_trial) -> Trial:
    return env_or_trial if isinstance(env_or_trial, Trial) else Trial(env_or_trial)


def spaces(env_or_trial) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Space]:
    """(observation_space, action_space) of an `Env` or a `Trial`."""
    obs = gymnasium.spaces.Box(-np.inf, np.inf, shape=(env_or_trial.obs_dim,), dtype=np.float32)
    if env_or_trial.discrete:
        act = gymnasium.spaces.Discrete(env_or_trial.action_dim)
    else:
        act = gymnasium.spaces.Box(-1.0, 1.0, shape=(env_or_trial.action_dim,), dtype=np.float32)
    return obs, act


@functools.cache
def _jitted(trial: Trial, fixed_task: bool):
    reset = jax.jit(trial.reset)
    step = jax.jit(functools.partial(trial.step, resample_task=not fixed_task))
    return reset, step


class GymnasiumEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, trial_or_env, task: Any = None, seed: int = 0):
        self.trial = _as_trial(trial_or_env)
        self.task = task
        self.observation_space, self.action_space = spaces(self.trial)
        self._reset_fn, self._step_fn = _jitted(self.trial, task is not None)
        self._key = jax.random.PRNGKey(seed)
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, key = jax.random.split(self._key)
        self._state, obs = self._reset_fn(key, self.task)
        return np.asarray(obs, np.float32), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self.trial.discrete:
            action = jnp.asarray(action, jnp.int32).reshape(())
        else:
            action = jnp.asarray(action, jnp.float32).reshape(self.action_space.shape)
        self._state, ts = self._step_fn(self._state, action)
        terminated = bool(ts.done)
        obs = ts.next_obs if terminated else ts.obs
        info = {"episode_done": bool(ts.episode_done)}
        return np.asarray(obs, np.float32), float(ts.reward), terminated, False, info

    @property
    def current_task(self):
        """The task of the running trial (a pytree of numpy arrays)."""
        return None if self._state is None else jax.tree.map(np.asarray, self._state.task)
