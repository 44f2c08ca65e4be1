"""PPO's clipped surrogate, clipped value loss and entropy bonus.

The value loss is 0.5 * max(l(v), l(v_clipped)) with l the squared error (`value_loss="mse"`) or
the Huber loss with delta 1 (`"huber"`, torch's smooth L1: VariBAD's PPO default).
"""

from __future__ import annotations

import jax.numpy as jnp
import optax


def normalise_advantages(advantages):
    """Zero mean, unit std over all of `advantages` (the trainer passes the whole rollout, as the reference)."""
    return (advantages - advantages.mean()) / (advantages.std() + 1e-5)


def ppo_loss(new_logp, old_logp, advantages, new_value, old_value, returns, entropy, *,
             clip_eps: float, value_coef: float, entropy_coef: float, value_loss: str = "mse"):
    """All inputs share one shape (e.g. (T, B)); `advantages` already normalised (`normalise_advantages`).
    Returns (total, dict of parts), each a mean over the samples."""
    log_ratio = new_logp - old_logp
    ratio = jnp.exp(log_ratio)
    surrogate = jnp.minimum(ratio * advantages, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * advantages)
    policy_loss = -surrogate.mean()
    v_clipped = old_value + jnp.clip(new_value - old_value, -clip_eps, clip_eps)
    err = optax.losses.huber_loss if value_loss == "huber" else optax.losses.squared_error
    v_loss = 0.5 * jnp.maximum(err(new_value, returns), err(v_clipped, returns)).mean()
    ent = entropy.mean()
    total = policy_loss + value_coef * v_loss - entropy_coef * ent
    approx_kl = ((ratio - 1) - log_ratio).mean()  # k3 estimator of KL(old || new); inf, not NaN, if ratio overflows
    return total, {"policy_loss": policy_loss, "value_loss": v_loss, "entropy": ent, "approx_kl": approx_kl}
