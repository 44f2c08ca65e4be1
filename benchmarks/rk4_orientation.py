"""How does the installed MuJoCo's RK4 integrate a free joint's orientation, against MJX's?

MJX 3.17's `rungekutta4` builds each stage's qpos with `_integrate_pos` (the exponential map of the stage's
angular velocity) and ends with the exponential map of the B-weighted angular velocities, as the textbook RK4
composition of `mj_forward` passes with `mj_integratePos` does (that composition equals `mjx.step` to 1e-15 on the
ant, BENCHMARKS.md session 32). This steps one RK4 substep of a free, gravity-free box (no contacts, no joints
besides the free joint) natively (`mj_step`) and compares its quaternion with two compositions of native forward
passes: (a) that exponential-map scheme, (b) RK4 on the quaternion ODE dq/dt = q * (0, w) / 2 (stage quaternions
from that derivative, normalised; the final one normalised). Prints each one's largest quaternion difference from
`mj_step`; hinge-only models compose exactly under (a) (checked here too).

    python benchmarks/rk4_orientation.py
"""

from __future__ import annotations

import copy
import sys

import mujoco
import numpy as np

B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0
A = (0.5, 0.5, 1.0)
BOX = """<mujoco><option integrator="RK4" timestep="0.01" gravity="0 0 0"/><worldbody><body><freejoint/>
<geom type="box" size="0.1 0.2 0.3"/></body></worldbody></mujoco>"""
PENDULUM = """<mujoco><option integrator="RK4" timestep="0.01"/><worldbody><body><joint axis="0 1 0" damping="1"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/><body pos="0.3 0 0"><joint axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/></body></body></worldbody></mujoco>"""


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def qdot(q, w):
    return 0.5 * qmul(q, np.r_[0.0, w])


def stages(m, d0, quaternion_ode: bool):
    """(qpos, qvel, qacc) of the four RK4 stages from native forward passes."""
    h = m.opt.timestep
    s = copy.copy(d0)
    mujoco.mj_forward(m, s)
    out = [(s.qpos.copy(), s.qvel.copy(), s.qacc.copy())]
    q0, v0 = out[0][0], out[0][1]
    for a in A:
        q_prev, v_prev, acc_prev = out[-1]
        q = q0.copy()
        if quaternion_ode:
            q[:3] += a * h * v_prev[:3]
            quat = q0[3:7] + a * h * qdot(q_prev[3:7], v_prev[3:6])
            q[3:7] = quat / np.linalg.norm(quat)
        else:
            mujoco.mj_integratePos(m, q, a * v_prev, h)
        st = copy.copy(s)
        st.qpos[:], st.qvel[:] = q, v0 + a * h * acc_prev
        mujoco.mj_forward(m, st)
        out.append((q, st.qvel.copy(), st.qacc.copy()))
    return out


def composed_qpos(m, d0, quaternion_ode: bool):
    h = m.opt.timestep
    st = stages(m, d0, quaternion_ode)
    q0 = st[0][0]
    if not quaternion_ode:
        q = q0.copy()
        mujoco.mj_integratePos(m, q, sum(b * v for b, (_, v, _) in zip(B, st, strict=True)), h)
        return q
    q = q0.copy()
    q[:3] += h * sum(b * v[:3] for b, (_, v, _) in zip(B, st, strict=True))
    quat = q0[3:7] + h * sum(b * qdot(qs[3:7], v[3:6]) for b, (qs, v, _) in zip(B, st, strict=True))
    q[3:7] = quat / np.linalg.norm(quat)
    return q


def main() -> int:
    print(f"mujoco {mujoco.__version__}; one RK4 substep, largest |qpos difference| from mj_step")
    rng = np.random.default_rng(0)
    m = mujoco.MjModel.from_xml_string(PENDULUM)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = rng.standard_normal(m.nq), 3 * rng.standard_normal(m.nv)
    ref = copy.copy(d)
    mujoco.mj_step(m, ref)
    print(f"  hinges, exponential-map composition: {np.abs(composed_qpos(m, d, False) - ref.qpos).max():.3g}")
    m = mujoco.MjModel.from_xml_string(BOX)
    d = mujoco.MjData(m)
    d.qvel[:] = 3 * rng.standard_normal(m.nv)
    d.qpos[3:7] = np.array([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
    ref = copy.copy(d)
    mujoco.mj_step(m, ref)
    for ode, label in ((False, "exponential-map composition (MJX's)"), (True, "RK4 on the quaternion ODE")):
        print(f"  free box, {label}: {np.abs(composed_qpos(m, d, ode) - ref.qpos).max():.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
