"""Meta-World's v2 reward shaping in JAX: a tolerance with a long-tail sigmoid and the Hamacher product.

    tolerance(x, lo, hi, margin) = 1                               for lo <= x <= hi
                                 = 1 / ((d * s)^2 + 1)             else, d = distance to the bounds / margin,
                                                                   s = sqrt(1 / value_at_margin - 1)
                                   (0 outside the bounds when margin = 0)
        with sigmoid="gaussian":   exp(-(d * s)^2 / 2),            s = sqrt(-2 ln(value_at_margin))
    hamacher(a, b) = a b / (a + b - a b)      (0 where a = b = 0)

These are the `long_tail` and `gaussian` cases of `metaworld.utils.reward_utils.tolerance` (default value 0.1
at the margin) and its `hamacher_product`, the ones the Sawyer v2 rewards need; `gripper_caging` is
`SawyerXYZEnv._gripper_caging_reward`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

VALUE_AT_MARGIN = 0.1


def tolerance(x, lo: float, hi: float, margin, value_at_margin: float = VALUE_AT_MARGIN, sigmoid: str = "long_tail"):
    """1 inside [lo, hi], decaying as a `sigmoid` ("long_tail" | "gaussian") of the distance to the bounds in
    units of `margin`."""
    inside = (lo <= x) & (x <= hi)
    safe = jnp.where(margin > 0, margin, 1.0)
    d = jnp.where(x < lo, lo - x, x - hi) / safe
    if sigmoid == "long_tail":
        decay = 1.0 / ((d * np.sqrt(1.0 / value_at_margin - 1.0)) ** 2 + 1.0)
    elif sigmoid == "gaussian":
        decay = jnp.exp(-0.5 * (d * np.sqrt(-2.0 * np.log(value_at_margin))) ** 2)
    else:
        raise ValueError(f"sigmoid {sigmoid!r} is not implemented; valid: 'long_tail', 'gaussian'")
    return jnp.where(inside, 1.0, jnp.where(margin > 0, decay, 0.0))


def hamacher(a, b):
    """The Hamacher product of `a` and `b` in [0, 1]: a fuzzy 'and', 0 where both are 0."""
    denom = a + b - a * b
    return jnp.where(denom > 0, a * b / jnp.where(denom > 0, denom, 1.0), 0.0)


def gripper_caging(action, obj, obj_init_pos, tcp, pads, init_tcp, *, obj_radius: float, pad_success_thresh: float,
                   object_reach_radius: float, xz_thresh: float, desired_gripper_effort: float = 1.0,
                   density: str = "low"):
    """Meta-World's `_gripper_caging_reward`: the pads caging `obj` in y (margins from the object's reset
    position), the fingertip midpoint `tcp` over it in x-z (margin from `init_tcp`), and-ed (Hamacher) with
    the gripper command once the cage is nearly complete; `density` "high" averages that with the cage,
    "medium" with a reach term. `pads (2, 3)`: the left and right pad positions; `action` unclipped."""
    caging = []
    for pad in (pads[0], pads[1]):
        margin = jnp.abs(jnp.abs(pad[1] - obj_init_pos[1]) - pad_success_thresh)
        caging.append(tolerance(jnp.abs(pad[1] - obj[1]), obj_radius, pad_success_thresh, margin))
    xz = np.array([0, 2])
    xz_margin = jnp.linalg.norm(obj_init_pos[xz] - init_tcp[xz]) - xz_thresh
    caged = hamacher(hamacher(*caging), tolerance(jnp.linalg.norm(tcp[xz] - obj[xz]), 0.0, xz_thresh, xz_margin))
    closed = jnp.minimum(jnp.maximum(0.0, action[-1]), desired_gripper_effort) / desired_gripper_effort
    grasp = hamacher(caged, jnp.where(caged > 0.97, closed, 0.0))
    if density == "high":
        return (grasp + caged) / 2.0
    if density == "medium":
        reach_margin = jnp.abs(jnp.linalg.norm(obj_init_pos - init_tcp) - object_reach_radius)
        reach = tolerance(jnp.linalg.norm(obj - tcp), 0.0, object_reach_radius, reach_margin)
        return (grasp + reach) / 2.0
    return grasp
