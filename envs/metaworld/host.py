"""Native Meta-World as a training environment: metaworld's own env, stepped on the host from the compiled loop.

`NativeMetaWorld(env_name, benchmark, split, task_seed, reward_version, workers)` is an `Env` whose simulator is
native Meta-World itself (metaworld 3.1.1 under MuJoCo 4, `native.py`), one task class with its 50 variations:
exact Meta-World, for users who want it and as the fallback of issues 38 and 39, at the host's speed.
`ml1_pick_place_native` is ML1 Pick-Place (v1 reward), and `ml10_native` (`NativeML10`) ML10's classes as a
mixture, as `ml10.py` on MJX (v2 rewards). Any ML1 or ML10 experiment runs on them with
`--set env=ml1_pick_place_native` or `--set env=ml10_native`.

It is pure, as every `Env` is. Its state is the native env's whole state, so that a step restores that state
into a native env, steps it once with metaworld's own `step` and reads the new state back. Stepping a restored
state gives bit for bit what stepping the env on would (`tests/test_metaworld_host.py`). So the env vmaps over
members, lives in checkpoints and resumes exactly, like the MJX tasks.

* **State** (`HostState.bits`): float64 values packed as pairs of uint32 (JAX keeps 32-bit types by default;
  the pairs carry float64 bit for bit). `Layout` lists them: MuJoCo's integration state (`mj_getState` with
  `mjSTATE_INTEGRATION`: time, qpos, qvel, act, the warm start, ctrl, applied forces, mocap poses, ...); the
  model's body and site positions (Meta-World's resets move the goal site, and fixtures in other classes);
  and every numeric attribute of the env object (`curr_path_length`, `_prev_obs`, `_target_pos`, the
  reward's per-episode constants such as `heightTarget`, the v1 reward's `pickCompleted`, ...). Their names and
  shapes come from the env itself after one reset and one step (`Layout.of`).
* **Reset**: Meta-World's reset is a function of the task alone (the hand reset from `mj_resetData`, then the
  task's object and goal), so the reset state and observation of each of the split's 50 tasks are computed
  once, natively, when the env is first used, and `reset` looks them up in JAX: no host call.
* **Step**: one `jax.pure_callback` per env step for the whole batch (members x envs, `vmap_method=
  "broadcast_all"`), split into up to `workers` contiguous chunks of at least `MIN_CHUNK` envs, stepped by as
  many spawned processes (each keeps one native env), or stepped in this process where `workers` is 0 or
  the batch is small. gymnasium's vector envs keep each env's
  state inside its worker process, where neither a checkpoint nor a vmap over members could reach it; these
  workers keep none.
* Observation, reward and success are native's: `obs` as float32, the reward of `reward_version`
  (for ML1 Pick-Place v1, the paper's, as `pick_place.py`), `info["success"]` of the step; 500-step episodes,
  two per trial, the class's 50 train or 50 test tasks of `metaworld.ML1(env_name, seed=task_seed)` or
  `metaworld.ML10(seed=task_seed)`.

Every env step waits for the host (a device-host round trip on a GPU); `benchmarks/bench_metaworld.py --host`
measures the rate. The workers are spawned processes, which import the main module: a script that builds
this env with workers guards its entry point (`if __name__ == "__main__":`), as Python's multiprocessing
asks. Rendering and the scripted policy's playback use the MJX env (`ml1_pick_place`). Requires the
`metaworld` extra (`make metaworld`).
"""

from __future__ import annotations

import atexit
import concurrent.futures
import functools
import multiprocessing
import os
import signal
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from hyperjax_envs.metaworld import native

OBS_DIM = 39
# a worker steps at least this many envs per call: with fewer, the round trip to a process costs about what
# it saves (BENCHMARKS.md, "Native Meta-World from the compiled loop")
MIN_CHUNK = 8
_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def _kind(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array:{value.dtype.str}"
    return f"np:{value.dtype.name}" if isinstance(value, np.generic) else f"py:{type(value).__name__}"


def _view_of(value, env) -> tuple[str, str, int] | None:
    """`(owner, field, start)` where `value` is a view into `env.data`'s or `env.model`'s array `field` from
    element `start` on, else None."""
    if not isinstance(value, np.ndarray) or value.base is None:
        return None
    for owner in ("data", "model"):
        obj = getattr(env, owner)
        for field in dir(obj):
            array = getattr(obj, field, None) if not field.startswith("_") else None
            if isinstance(array, np.ndarray) and array.size and np.shares_memory(array, value):
                if not value.flags.c_contiguous:
                    raise NotImplementedError(f"{type(env).__name__} holds a strided view of {owner}.{field}")
                offset = value.__array_interface__["data"][0] - array.__array_interface__["data"][0]
                return owner, field, offset // array.itemsize
    return None


def _numeric(value) -> bool:
    return isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)) or (
        isinstance(value, np.ndarray) and value.dtype.kind in "biuf")


@dataclass(frozen=True)
class Layout:
    """Where each part of a native env's state sits in its float64 vector: MuJoCo's integration state, the
    model's body and site positions, then the env's numeric attributes `(name, shape, kind)` in name order
    (`kind`: "py:int" for a Python scalar, "np:float64" for a NumPy scalar, "array:<f8" for an array).

    An attribute that is a view into the simulator's arrays is no state of its own: Meta-World's
    `get_body_com` returns a view of `data.xpos`, so pick-place's `init_left_pad` and `init_right_pad` follow
    the pads as they move (and its v2 reward reads them so). `views` lists those `(name, owner, field, start,
    shape)`, and `set` makes them the same views of the env it restores into."""

    n_physics: int
    n_body: int
    n_site: int
    attributes: tuple[tuple[str, tuple[int, ...], str], ...]
    views: tuple[tuple[str, str, str, int, tuple[int, ...]], ...] = ()

    @staticmethod
    def of(env) -> Layout:
        """The layout of `env`'s class: the numeric attributes it holds after a reset and after a step
        (some appear only once it has stepped, e.g. the v1 reward's `pickCompleted`)."""
        env.reset()
        found = {k: v for k, v in vars(env).items() if _numeric(v)}
        env.step(np.zeros(4))
        found |= {k: v for k, v in vars(env).items() if _numeric(v) and k not in found}
        views = {k: _view_of(v, env) for k, v in found.items()}
        attributes = tuple((k, np.shape(v), _kind(v)) for k, v in sorted(found.items()) if views[k] is None)
        return Layout(mujoco.mj_stateSize(env.model, _SPEC), env.model.nbody, env.model.nsite, attributes,
                      tuple((k, *views[k], np.shape(v)) for k, v in sorted(found.items()) if views[k] is not None))

    @functools.cached_property
    def _slots(self) -> tuple:
        """(name, slice of the vector, shape, kind family, type) of each attribute, in order."""
        at, out = self.n_physics + 3 * (self.n_body + self.n_site), []
        for name, shape, kind in self.attributes:
            n = int(np.prod(shape))
            family, _, type_name = kind.partition(":")
            cast = {"bool": bool, "int": int, "float": float}[type_name] if family == "py" else np.dtype(type_name)
            out.append((name, slice(at, at + n), shape, family, cast))
            at += n
        return tuple(out)

    @property
    def size(self) -> int:
        return self._slots[-1][1].stop if self.attributes else self.n_physics + 3 * (self.n_body + self.n_site)

    def get(self, env) -> np.ndarray:
        """(size,) float64: `env`'s state (an attribute it does not hold yet counts as zeros)."""
        x = np.zeros(self.size)
        mujoco.mj_getState(env.model, env.data, x[:self.n_physics], _SPEC)
        at = self.n_physics + 3 * self.n_body
        x[self.n_physics:at] = env.model.body_pos.ravel()
        x[at:at + 3 * self.n_site] = env.model.site_pos.ravel()
        state = vars(env)
        for name, where, _, _, _ in self._slots:
            value = state.get(name)
            if value is not None:
                x[where] = np.ravel(value)
        return x

    def set(self, env, x: np.ndarray) -> None:
        """Put the state `x` (from `get`) into `env`."""
        mujoco.mj_setState(env.model, env.data, x[:self.n_physics], _SPEC)
        at = self.n_physics + 3 * self.n_body
        env.model.body_pos[:] = x[self.n_physics:at].reshape(-1, 3)
        env.model.site_pos[:] = x[at:at + 3 * self.n_site].reshape(-1, 3)
        state = vars(env)
        for name, where, shape, family, cast in self._slots:
            if family == "py":
                state[name] = cast(x[where.start])
            elif family == "np":
                state[name] = cast.type(x[where.start])
            else:
                state[name] = x[where].reshape(shape).astype(cast)
        for name, owner, field, start, shape in self.views:
            flat = getattr(getattr(env, owner), field).reshape(-1)  # a view: MjData's arrays are contiguous
            state[name] = flat[start:start + int(np.prod(shape))].reshape(shape)


def pack(x: np.ndarray) -> np.ndarray:
    """float64 (..., n) -> uint32 (..., 2n), the same bits."""
    return np.ascontiguousarray(x, np.float64).view(np.uint32)


def unpack(bits: np.ndarray) -> np.ndarray:
    """uint32 (..., 2n) -> float64 (..., n)."""
    return np.ascontiguousarray(bits, np.uint32).view(np.float64)


# --- the host side: native envs, in this process or in the workers ------------------------------------------

_ENVS: dict = {}  # (env_name, reward_version) -> (env, layout), one per process


def _native(env_name: str, reward_version: str):
    """A native env of the class `env_name` (any task set: a step restores every task-dependent value)."""
    key = (env_name, reward_version)
    if key not in _ENVS:
        env, tasks = native.make_ml1("train", 0, reward_version, env_name)
        env.set_task(tasks[0])
        _ENVS[key] = env, Layout.of(env)
    return _ENVS[key]


def step_native(env_name: str, reward_version: str, bits: np.ndarray, actions: np.ndarray):
    """Step each state of `bits (k, 2n)` once under `actions (k, 4)` with native Meta-World -> (bits (k, 2n),
    obs (k, 39) float32, reward (k,) float32, success (k,) bool)."""
    env, layout = _native(env_name, reward_version)
    x = unpack(bits)
    out = np.empty_like(x)
    obs = np.empty((len(x), OBS_DIM), np.float32)
    reward = np.empty(len(x), np.float32)
    success = np.empty(len(x), bool)
    for i in range(len(x)):
        layout.set(env, x[i])
        o, r, _, _, info = env.step(np.asarray(actions[i], np.float64))
        out[i], obs[i], reward[i], success[i] = layout.get(env), o, r, bool(info["success"])
    return pack(out), obs, reward, success


def _step_chunk(args):
    return step_native(*args)


def _ignore_interrupts() -> None:
    # Ctrl-C reaches the whole process group: the trainer finishes its chunk and saves, so its workers go on
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@functools.cache
def _pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    # spawned, not forked: JAX's runtime does not survive fork()
    pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                  initializer=_ignore_interrupts)
    atexit.register(pool.shutdown, wait=False, cancel_futures=True)
    return pool


# --- the env ------------------------------------------------------------------------------------------------


class HostTask(NamedTuple):
    index: jax.Array  # () int32, which of the split's 50 tasks


class HostState(NamedTuple):
    bits: jax.Array  # (2 * Layout.size,) uint32, the native env's state as float64 bits
    success: jax.Array  # () bool, `info["success"]` of the step that produced this state


BENCHMARKS = ("ML1", "ML10")


@dataclass(frozen=True)
class NativeMetaWorld:
    env_name: str = native.ML1_ENV  # the task class, e.g. "pick-place-v3"
    benchmark: str = "ML1"  # whose variations: metaworld.ML1(env_name, task_seed) or metaworld.ML10(task_seed)
    split: str = "train"  # "train" | "test": which 50 variations
    task_seed: int = 0  # the seed of the benchmark whose variations are used
    reward_version: str = "v1"
    workers: int = -1  # host processes that step the batch; 0: this process; -1: one per CPU core
    episode_length: int = 500
    episodes_per_trial: int = 2

    obs_dim: int = OBS_DIM
    action_dim: int = 4
    discrete: bool = False

    def __post_init__(self):
        _check(self.split, self.workers)
        if self.benchmark not in BENCHMARKS:
            raise ValueError(f"benchmark must be one of {', '.join(BENCHMARKS)}, got {self.benchmark!r}")
        if self.reward_version not in ("v1", "v2"):
            raise ValueError(f"reward_version must be 'v1' or 'v2', got {self.reward_version!r}")

    @functools.cached_property
    def _resets(self) -> tuple[np.ndarray, np.ndarray]:
        """The reset state (50, 2n) uint32 and observation (50, 39) float32 of each task of the split."""
        if self.benchmark == "ML1":
            env, tasks = native.make_ml1(self.split, self.task_seed, self.reward_version, self.env_name)
        else:
            env, tasks = native.make_ml10(self.env_name, self.split, self.task_seed, self.reward_version)
        layout = _native(self.env_name, self.reward_version)[1]
        env.set_task(tasks[0])
        if Layout.of(env) != layout:
            raise RuntimeError(f"{self.env_name}'s native state differs between its {self.benchmark} env and ML1's")
        states, observations = [], []
        for task in tasks:
            env.set_task(task)
            obs, _ = env.reset()
            states.append(layout.get(env))
            observations.append(obs)
        return pack(np.stack(states)), np.asarray(observations, np.float32)

    @property
    def n_workers(self) -> int:
        return (os.cpu_count() or 1) if self.workers < 0 else self.workers

    def sample_task(self, key: jax.Array) -> HostTask:
        return HostTask(jax.random.randint(key, (), 0, len(self._resets[0])))

    def reset(self, key: jax.Array, task: HostTask):
        bits, obs = self._resets
        return HostState(jnp.asarray(bits)[task.index], jnp.bool_(False)), jnp.asarray(obs)[task.index]

    def _host_step(self, bits: np.ndarray, actions: np.ndarray):
        lead = bits.shape[:-1]
        bits, actions = bits.reshape(-1, bits.shape[-1]), actions.reshape(-1, actions.shape[-1])
        n_chunks = min(self.n_workers, -(-len(bits) // MIN_CHUNK))
        if n_chunks <= 1:
            parts = [step_native(self.env_name, self.reward_version, bits, actions)]
        else:
            chunks = np.array_split(np.arange(len(bits)), n_chunks)
            parts = list(_pool(self.n_workers).map(
                _step_chunk, [(self.env_name, self.reward_version, bits[c], actions[c]) for c in chunks]))
        return tuple(np.concatenate(p).reshape(lead + p[0].shape[1:]) for p in zip(*parts, strict=True))

    def step(self, key: jax.Array, state: HostState, action: jax.Array):
        shapes = (jax.ShapeDtypeStruct(state.bits.shape, jnp.uint32), jax.ShapeDtypeStruct((OBS_DIM,), jnp.float32),
                  jax.ShapeDtypeStruct((), jnp.float32), jax.ShapeDtypeStruct((), jnp.bool_))
        bits, obs, reward, success = jax.pure_callback(self._host_step, shapes, state.bits,
                                                       action.astype(jnp.float32), vmap_method="broadcast_all")
        return HostState(bits, success), obs, reward, jnp.bool_(False)

    def success(self, state: HostState) -> jax.Array:
        """() bool: Meta-World's `info["success"]` of the step that produced `state`."""
        return state.success


@dataclass(frozen=True)
class NativeML10:
    """Meta-World ML10 on native Meta-World: a mixture (`hyperjax_envs.trial.MixtureTrial`) of one
    `NativeMetaWorld` per class of its split, with `metaworld.ML10(task_seed)`'s variations and v2 rewards, laid
    out as `ml10.ML10` (MJX) lays out its classes. Each class's block of the batch is one host call per step."""

    split: str = "train"  # "train": the ten training classes | "test": the five held-out classes
    task_seed: int = 0
    workers: int = -1
    episodes_per_trial: int = 2

    obs_dim: int = OBS_DIM
    action_dim: int = 4
    discrete: bool = False
    episode_length: int = 500

    def __post_init__(self):
        _check(self.split, self.workers)

    @property
    def class_names(self) -> tuple[str, ...]:
        from hyperjax_envs.metaworld import tasks

        return tasks.ML10_TRAIN if self.split == "train" else tasks.ML10_TEST

    @functools.cached_property
    def members(self) -> tuple[NativeMetaWorld, ...]:
        return tuple(NativeMetaWorld(env_name=name, benchmark="ML10", split=self.split, task_seed=self.task_seed,
                                     reward_version="v2", workers=self.workers, episode_length=self.episode_length,
                                     episodes_per_trial=self.episodes_per_trial) for name in self.class_names)


def _check(split: str, workers: int) -> None:
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    if workers < -1:
        raise ValueError(f"workers must be -1 (one per CPU core), 0 (this process) or a count, got {workers}")
    if not native.available():
        raise ValueError("the native Meta-World env needs the metaworld package: run `make metaworld`")
