"""Action distributions: categorical over logits, diagonal Gaussian with a learned log-std."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def sample(key, actor_out, log_std, discrete: bool):
    if discrete:
        return jax.random.categorical(key, actor_out)
    return actor_out + jnp.exp(log_std) * jax.random.normal(key, actor_out.shape)


def log_prob(actor_out, log_std, action, discrete: bool):
    if discrete:
        logp = jax.nn.log_softmax(actor_out)
        return jnp.take_along_axis(logp, action[..., None].astype(jnp.int32), axis=-1)[..., 0]
    z = (action - actor_out) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def entropy(actor_out, log_std, discrete: bool):
    if discrete:
        logp = jax.nn.log_softmax(actor_out)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    return jnp.broadcast_to(jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e)), actor_out.shape[:-1])


def mode(actor_out, discrete: bool):
    """The most likely action: the argmax of the logits, or the Gaussian's mean."""
    return jnp.argmax(actor_out, axis=-1) if discrete else actor_out
