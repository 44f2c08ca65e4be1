"""Running mean / variance (Welford over batches) for observations, latents and returns."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class RunningStats(NamedTuple):
    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init_stats(shape=()) -> RunningStats:
    return RunningStats(jnp.zeros(shape), jnp.ones(shape), jnp.float32(1e-4))


def update_stats(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge a batch `(N, *shape)` into the running statistics (parallel-variance formula)."""
    b_mean, b_var, b_count = batch.mean(0), batch.var(0), batch.shape[0]
    delta = b_mean - stats.mean
    total = stats.count + b_count
    mean = stats.mean + delta * b_count / total
    m2 = stats.var * stats.count + b_var * b_count + delta**2 * stats.count * b_count / total
    return RunningStats(mean, m2 / total, total)


def normalise(stats: RunningStats, x: jax.Array, clip: float = 10.0) -> jax.Array:
    return jnp.clip((x - stats.mean) / jnp.sqrt(stats.var + 1e-8), -clip, clip)


def scale_rewards(stats: RunningStats, rewards: jax.Array, clip: float = 10.0) -> jax.Array:
    """Divide rewards by the running std of the discounted return (no centring), as VecNormalize."""
    return jnp.clip(rewards / jnp.sqrt(stats.var + 1e-8), -clip, clip)


def discounted_return(ret: jax.Array, reward: jax.Array, done: jax.Array, gamma: float) -> jax.Array:
    """The running discounted return whose statistics scale rewards, as VecNormalize: add the reward, then
    reset where the trial ended (`done`), so a trial's last step contributes 0 and the next starts afresh."""
    return jnp.where(done, 0.0, ret * gamma + reward)
