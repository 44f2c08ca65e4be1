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

`JaxVectorEnv(trial_or_env, num_envs, task=None, seed=0)` is a `gymnasium.vector.VectorEnv` that resets and
steps all `num_envs` trials in one jitted, vmapped call (numpy `(num_envs, ...)` in and out). Its autoreset
mode is SAME_STEP: on the step that ends a trial, `terminated` is True, the returned observation already
starts that env's next trial, and the state reached is in `info["final_obs"]` (rows masked by
`info["_final_obs"]`).

Importing this module registers one gymnasium id per task distribution of `hyperjax_envs.registry`,
`hyperjax/<CamelCaseName>-v0` (`hyperjax/GridWorld-v0`, `hyperjax/CheetahDir-v0`, ...):
`gymnasium.make(id, task=None, seed=0, episodes_per_trial=None)` gives a `GymnasiumEnv`, and
`gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")` a `JaxVectorEnv`. The form
`gymnasium.make("hyperjax_envs.gym_adapter:hyperjax/GridWorld-v0")` imports the module first, so it also
works in a fresh (spawned) process.

Processes: JAX's runtime does not survive `fork()` once it has started, so a process forked after JAX ran
anything (AsyncVectorEnv's default context on Linux, when the parent had used JAX) is refused: the adapter
raises `RuntimeError(FORK_ERROR)` at its first reset, instead of hanging. `AsyncVectorEnv(...,
context="spawn")` (or "forkserver") works, and so does "fork" from a parent in which JAX never ran (the
adapter itself runs nothing in JAX before its first reset). `JaxVectorEnv` needs no subprocesses at all.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from hyperjax_envs import registry
from hyperjax_envs.trial import Trial

FORK_ERROR = (
    "hyperjax's gymnasium adapter cannot run in a process forked after JAX started (its runtime threads do not "
    "survive fork(): the process would hang); this is gymnasium.vector.AsyncVectorEnv's default context on Linux. "
    "Use AsyncVectorEnv(env_fns, context='spawn') (or 'forkserver'), or step all envs in one jitted call with "
    "hyperjax_envs.gym_adapter.JaxVectorEnv, i.e. gymnasium.make_vec(id, num_envs, "
    "vectorization_mode='vector_entry_point')")


def _jax_started() -> bool:
    """Has this process's JAX runtime started (a backend been created)?"""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a JAX without this query: assume it has, and refuse fork
        return True


_forked_after_jax = False


def _after_fork_in_child() -> None:
    global _forked_after_jax
    _forked_after_jax = _forked_after_jax or _jax_started()  # module state is the parent's at the fork


os.register_at_fork(after_in_child=_after_fork_in_child)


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


class _KeyedReset:
    """The randomness of both adapters: a JAX key made at the first reset (nothing runs in JAX before, so the
    adapter can be created before a fork), re-seeded by `reset(seed=...)`, split at every reset."""

    def _reset_key(self, seed: int | None) -> jax.Array:
        if _forked_after_jax:
            raise RuntimeError(FORK_ERROR)
        if seed is not None or self._key is None:
            self._key = jax.random.PRNGKey(self._seed if seed is None else seed)
        self._key, key = jax.random.split(self._key)
        return key


class GymnasiumEnv(_KeyedReset, gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, trial_or_env, task: Any = None, seed: int = 0):
        self.trial = _as_trial(trial_or_env)
        self.task = task
        self.observation_space, self.action_space = spaces(self.trial)
        self._reset_fn, self._step_fn = _jitted(self.trial, task is not None)
        self._seed, self._key = seed, None  # the key is made at the first reset: nothing runs in JAX before
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        key = self._reset_key(seed)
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


class JaxVectorEnv(_KeyedReset, gymnasium.vector.VectorEnv):
    """`num_envs` trials of one task distribution, reset and stepped together in one jitted, vmapped call."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, trial_or_env, num_envs: int, task: Any = None, seed: int = 0):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.trial = _as_trial(trial_or_env)
        self.num_envs, self.task = num_envs, task
        self.single_observation_space, self.single_action_space = spaces(self.trial)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        reset, step = _jitted(self.trial, task is not None)
        self._reset_fn = jax.jit(jax.vmap(reset, in_axes=(0, None)))
        self._step_fn = jax.jit(jax.vmap(step))
        self._seed, self._key, self._state = seed, None, None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a trial in every env; returns (observations (num_envs, obs_dim), {})."""
        super().reset(seed=seed)
        key = self._reset_key(seed)
        self._state, obs = self._reset_fn(jax.random.split(key, self.num_envs), self.task)
        return np.asarray(obs, np.float32), {}

    def step(self, actions):
        """Advance every env one step: (obs, rewards, terminated, truncated, info), each with a leading
        num_envs axis; a terminated env's obs starts its next trial (see `info["final_obs"]`)."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self.trial.discrete:
            actions = jnp.asarray(actions, jnp.int32).reshape(self.num_envs)
        else:
            actions = jnp.asarray(actions, jnp.float32).reshape(self.action_space.shape)
        self._state, ts = self._step_fn(self._state, actions)
        ts = jax.device_get(ts)
        done = np.asarray(ts.done, bool)
        info = {"episode_done": np.asarray(ts.episode_done, bool), "_episode_done": np.ones(self.num_envs, bool)}
        if done.any():
            info["final_obs"], info["_final_obs"] = np.asarray(ts.next_obs, np.float32), done
        return (np.asarray(ts.obs, np.float32), np.asarray(ts.reward, np.float32), done,
                np.zeros(self.num_envs, bool), info)

    @property
    def current_tasks(self):
        """The tasks of the running trials (a pytree of numpy arrays with a leading num_envs axis)."""
        return None if self._state is None else jax.tree.map(np.asarray, self._state.task)


# ------------------------------------------------------------------------------ gymnasium ids

def gymnasium_id(name: str) -> str:
    """The gymnasium id of a task distribution: 'grid_world' -> 'hyperjax/GridWorld-v0'."""
    return "hyperjax/" + "".join(part.capitalize() for part in name.split("_")) + "-v0"


_trials: dict[tuple, Trial] = {}  # built in this process (or inherited through fork: see make_env)


def _trial(name: str, episodes_per_trial: int | None, env_kwargs: dict) -> Trial:
    key = (name, episodes_per_trial, tuple(sorted(env_kwargs.items())))
    if key not in _trials:
        if _forked_after_jax:  # building the env could itself run JAX, and hang
            raise RuntimeError(FORK_ERROR)
        _trials[key] = Trial(registry.make(name, **env_kwargs), episodes_per_trial)
    return _trials[key]


def make_env(name: str, task: Any = None, seed: int = 0, episodes_per_trial: int | None = None,
             **env_kwargs) -> GymnasiumEnv:
    """gymnasium's entry point for `hyperjax/...` ids: a `GymnasiumEnv` of the named task distribution."""
    return GymnasiumEnv(_trial(name, episodes_per_trial, env_kwargs), task=task, seed=seed)


def make_vector_env(name: str, num_envs: int, task: Any = None, seed: int = 0,
                    episodes_per_trial: int | None = None, **env_kwargs) -> JaxVectorEnv:
    """gymnasium's vector entry point for `hyperjax/...` ids: a `JaxVectorEnv`."""
    return JaxVectorEnv(_trial(name, episodes_per_trial, env_kwargs), num_envs, task=task, seed=seed)


def register_all() -> list[str]:
    """Register every task distribution of `hyperjax_envs.registry` with gymnasium; returns the ids."""
    ids = []
    for name in registry.names():
        env_id = gymnasium_id(name)
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=f"{__name__}:make_env",
                               vector_entry_point=f"{__name__}:make_vector_env", kwargs={"name": name})
        ids.append(env_id)
    return ids


register_all()
