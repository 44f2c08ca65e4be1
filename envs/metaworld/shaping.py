"""Meta-World's v2 reward shaping in JAX: a tolerance with a long-tail sigmoid and the Hamacher product.

    tolerance(x, lo, hi, margin) = 1                               for lo <= x <= hi
                                 = 1 / ((d * s)^2 + 1)             else, d = distance to the bounds / margin,
                                                                   s = sqrt(1 / value_at_margin - 1)
                                   (0 outside the bounds when margin = 0)
    hamacher(a, b) = a b / (a + b - a b)      (0 where a = b = 0)

These are the `long_tail` case of `metaworld.utils.reward_utils.tolerance` (default value 0.1 at the margin)
and its `hamacher_product`, the only ones the Sawyer v2 rewards used here need.
"""

from __future__ import annotations

import jax.numpy as jnp

VALUE_AT_MARGIN = 0.1


def tolerance(x, lo: float, hi: float, margin, value_at_margin: float = VALUE_AT_MARGIN):
    """1 inside [lo, hi], decaying as a long-tail sigmoid of the distance to the bounds in units of `margin`."""
    inside = (lo <= x) & (x <= hi)
    safe = jnp.where(margin > 0, margin, 1.0)
    d = jnp.where(x < lo, lo - x, x - hi) / safe
    scale = jnp.sqrt(1.0 / value_at_margin - 1.0)
    outside = jnp.where(margin > 0, 1.0 / ((d * scale) ** 2 + 1.0), 0.0)
    return jnp.where(inside, 1.0, outside)


def hamacher(a, b):
    """The Hamacher product of `a` and `b` in [0, 1]: a fuzzy 'and', 0 where both are 0."""
    denom = a + b - a * b
    return jnp.where(denom > 0, a * b / jnp.where(denom > 0, denom, 1.0), 0.0)
