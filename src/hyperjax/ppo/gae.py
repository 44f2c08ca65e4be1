"""Generalised advantage estimation over a rollout, with trial boundaries as terminals."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """rewards, values, dones: (T, B); last_value: (B,). Returns (advantages, returns), (T, B).

    `dones[t]` means the trial ended with transition t, so V(s_{t+1}) is not bootstrapped.
    """

    def backward(carry, xs):
        next_adv, next_value = carry
        r, v, d = xs
        not_done = 1.0 - d.astype(jnp.float32)
        delta = r + gamma * next_value * not_done - v
        adv = delta + gamma * lam * not_done * next_adv
        return (adv, v), adv

    _, adv = jax.lax.scan(backward, (jnp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values
