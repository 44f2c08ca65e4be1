"""Meta-World's scripted pick-place policy (`SawyerPickPlaceV3Policy`) as a pure JAX function.

Used to check the MJX port against native Meta-World (equal success rates over the task variations)
and as a known-good controller. It needs the goal, which ML1 zeroes in the observation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def pick_place_action(obs: jax.Array, goal: jax.Array) -> jax.Array:
    """(39,) observation, (3,) goal -> (4,) action, the same as metaworld 3.1.1's policy (unclipped)."""
    hand, opening, puck = obs[:3], obs[3], obs[4:7]
    target_puck = puck + jnp.array([-0.005, 0.0, 0.0])
    above = jnp.linalg.norm(hand[:2] - target_puck[:2]) > 0.02
    descend = (jnp.abs(hand[2] - target_puck[2]) > 0.05) & (target_puck[2] < 0.04)
    closing = opening > 0.73
    desired = jnp.where(
        above,
        target_puck + jnp.array([0.0, 0.0, 0.1]),
        jnp.where(descend, target_puck + jnp.array([0.0, 0.0, 0.03]), jnp.where(closing, hand, goal)),
    )
    grab = jnp.where(jnp.linalg.norm(hand - puck) < 0.07, 1.0, 0.0)
    return jnp.concatenate([10.0 * (desired - hand), grab[None]]).astype(jnp.float32)
