"""PPO's clipped surrogate, clipped value loss and entropy bonus."""

from __future__ import annotations

import jax.numpy as jnp


def ppo_loss(new_logp, old_logp, advantages, new_value, old_value, returns, entropy, *,
             clip_eps: float, value_coef: float, entropy_coef: float):
    """All inputs share one shape (e.g. (T, B)). Returns (total, dict of parts)."""
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-5)
    ratio = jnp.exp(new_logp - old_logp)
    surrogate = jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * adv)
    policy_loss = -surrogate.mean()
    v_clipped = old_value + jnp.clip(new_value - old_value, -clip_eps, clip_eps)
    value_loss = 0.5 * jnp.maximum((new_value - returns) ** 2, (v_clipped - returns) ** 2).mean()
    ent = entropy.mean()
    total = policy_loss + value_coef * value_loss - entropy_coef * ent
    approx_kl = ((ratio - 1) - jnp.log(ratio)).mean()
    return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent, "approx_kl": approx_kl}
