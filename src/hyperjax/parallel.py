"""Data parallelism over local devices with JAX's own sharding (a `Mesh` and `NamedSharding`s).

A run's state is vmapped over members (seeds x learning rates); inside each member the
environments form the batch axis. `shard_state` lays the state out on a one-axis mesh of
`devices`, and the same jitted chunk then runs SPMD: XLA partitions it and inserts the
collectives (gradient sums over the env axis, gathers for the PPO minibatches), so the results
are those of one device up to the order of float reductions.

* members divisible by the device count: the member axis is split, each device trains whole
  seeds and nothing crosses devices (the efficient case for sweeps);
* otherwise the env axis of every member is split (`num_envs` must divide evenly): the
  per-env parts of the state (`TrainState.env`, the VAE's per-env trial slots) are sharded,
  parameters, optimiser and normaliser states are replicated.

A run over several processes joins them first (distributed.py); `jax.devices()` then lists every process's
devices, the mesh spans them all, and the same code runs in every process.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from hyperjax.config import ConfigError

AXIS = "devices"


def pick_devices(count: int | None) -> list:
    """The first `count` devices (None: all of them); ConfigError if there are fewer."""
    devices = jax.devices()
    if count is None:
        return devices
    if not 1 <= count <= len(devices):
        raise ConfigError(f"invalid value for --devices={count}: this machine has {len(devices)} "
                          f"{devices[0].platform} device(s)")
    return devices[:count]


def _per_env(path) -> bool:
    """Leaves with an env axis after the member axis: `TrainState.env` and the VAE's trial buffer."""
    names = [getattr(k, "name", None) for k in path]
    return names[:1] == ["env"] or names[:2] == ["vae", "buffer"]


def state_shardings(state, devices: list, members: int, num_envs: int):
    """NamedShardings for every leaf of the vmapped `TrainState` `state` (see the module docstring)."""
    mesh = Mesh(np.asarray(devices), (AXIS,))
    n = len(devices)
    if members % n == 0:
        return jax.tree.map(lambda _: NamedSharding(mesh, P(AXIS)), state)
    if num_envs % n:
        raise ConfigError(f"invalid value for --devices={n}: it must divide the members ({members}) or "
                          f"num_envs ({num_envs})")
    return jax.tree_util.tree_map_with_path(
        lambda path, _: NamedSharding(mesh, P(None, AXIS) if _per_env(path) else P()), state)


def replicated(devices: list) -> NamedSharding:
    return NamedSharding(Mesh(np.asarray(devices), (AXIS,)), P())


def sharded_init(trainer, devices: list, members: int):
    """The vmapped `trainer.init`, compiled to produce its state laid out on `devices` (`state_shardings`): with
    several processes each computes only its own shards."""
    init = jax.vmap(trainer.init)

    def placed(*args):
        shardings = state_shardings(jax.eval_shape(init, *args), devices, members, trainer.config.num_envs)
        return jax.jit(init, out_shardings=shardings)(*args)

    return placed


def sharded_chunk(trainer, state, devices: list, members: int):
    """(`state` laid out on `devices`, the compiled vmapped `trainer.run_chunk` that keeps that layout):
    `chunk(state, index)` runs chunk number `index` (one index for every member)."""
    shardings = state_shardings(state, devices, members, trainer.config.num_envs)
    state = jax.device_put(state, shardings)
    chunk = jax.jit(jax.vmap(trainer.run_chunk, in_axes=(0, None)), donate_argnums=0,
                    out_shardings=(shardings, replicated(devices))).lower(state, jnp.int32(0)).compile()
    return state, chunk
