"""Shared plumbing of the MuJoCo task distributions: models, physics settings, lean MJX stepping.

Shape (MuJoCo-Playground-like, no brax `PipelineEnv`): each task is a frozen dataclass of static
settings; the compiled `mjx.Model` is built once per distinct setting (cached, so the dataclass
stays hashable and closes over jitted functions) and every env method is a pure function of
(key, state, action).

Models (the task field `model`)
    "reference" (default): the models VariBAD simulated, shipped in `assets/` (see
        assets/PROVENANCE.md): gym's ant.xml, half_cheetah.xml, humanoid.xml as gymnasium ships them,
        and VariBAD's rand-params walker2d.xml converted to local coordinates. Each XML's own
        integrator, timestep, contact filtering and margins are kept. Solver: the XML's, except
        where MJX lacks it (humanoid.xml asks for PGS; MJX implements CG and Newton only, so Newton);
        iteration caps per `PHYSICS` (chosen to agree with native MuJoCo on contact steps; tested in
        tests/test_mujoco_physics.py).
    "brax": brax's copies of the gym models (`brax/envs/assets/*.xml`, read from the installed brax)
        with the fast settings brax's `backend='mjx'` envs use, for speed studies. These are other
        robots: Euler everywhere, only the feet (ant, humanoid) or a few geoms collide, humanoid
        condim 3 and no margin, walker at 0.002 s per physics step.

    The per-robot settings are in `PHYSICS`; every entry can be overridden through the task's
    fields (`solver`, `iterations`, `ls_iterations`, `eulerdamp`, `integrator`, `cone`; None = the
    model's).

    What MJX (JAX implementation, mujoco-mjx 3.17) does not reproduce: PGS (humanoid; Newton
    instead), and the tangent directions of its capsule-plane contact frames where a capsule is within
    30 degrees of the plane's normal, which changes friction under pyramidal cones (all four XMLs use
    MuJoCo's default pyramidal cone), and MuJoCo 4's RK4 integration of joint quaternions (MJX rotates
    by the exponential map of the weighted angular velocities). The tasks trace MJX with MuJoCo's frame
    for that pair (`mujoco_contact_frames`, a swap in MJX's collision table while our step is traced)
    and step RK4 models with `_rk4_step` (MJX's forward passes, MuJoCo's quaternion integration). With
    both, every step of the teacher-forced checks in tests/test_mujoco_physics.py agrees with native
    MuJoCo within their tight tolerances; BENCHMARKS.md has the measured figures.

Actions
    Tasks accept any real action (the policy's unclipped Gaussian sample, as VariBAD passes it to its
    envs). `ctrl_of` maps it affinely from [-1, 1] to the actuators' ctrlrange without clipping (the
    value VariBAD's envs write into `data.ctrl` and charge control cost on); `clip_ctrl` clamps it to
    the ctrlrange for the simulator, as MuJoCo does for limited actuators.

State and the "lagged" quantities
    The env state holds only the dynamic MuJoCo state that `mjx.step` reads (qpos, qvel,
    qacc_warmstart; ctrl is set from the action, time/act/mocap are unused by these models) plus
    the task and, where a reward needs it, the tracked position of the previous step. Each
    `step` rebuilds an `mjx.Data` from a constant template, runs `frame_skip` `mjx.step`s in a
    `lax.scan`, and keeps only those arrays: the trial wrapper's per-leaf `where` (auto-reset) then
    touches a few dozen floats per env instead of a whole `mjx.Data`.

    Like gym with mujoco-py, quantities that come out of MuJoCo's forward pass (`xpos`, `xipos`,
    `cinert`, `cvel`, `qfrc_actuator`, `cfrc_ext`) are read after `mj_step`, i.e. they belong to the
    forward pass at the start of the last substep (for RK4, the forward pass at the state the last
    substep started from). After the last `mjx.step` the Data still holds that forward pass, and
    `mjx.rne_postconstraint` (which fills `cfrc_ext`, as mj_forward did in MuJoCo 1.31/1.50, which
    VariBAD's README prescribes) is run on it once per env step where a task needs contact forces.

Cholesky on the CPU (scoped to the envs' physics)
    MJX factorises small dense matrices with `jax.scipy.linalg.cho_factor`. jaxlib 0.10's CPU
    Cholesky (LAPACK potrf) splits a large batch over XLA's intra-op thread pool and blocks its pool
    thread until the pieces are done; with as many factorisations in flight as the pool has threads
    (two on a 2-core machine) the process hangs (seen: a vmapped cheetah step at 1024+ envs on 2
    cores). So the CPU lowering rule of `cholesky_p` is replaced by one that emits XLA's own
    `stablehlo.cholesky` op for equations traced inside `physics_scope()` (an XLA-metadata context;
    every MJX call of these tasks runs inside it) and defers to jaxlib's own CPU lowering for every
    other Cholesky in the process. The GPU keeps cuSOLVER.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.resources
import pathlib
import warnings
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax._src.interpreters import mlir as _mlir_internal
from jax.experimental.xla_metadata import set_xla_metadata
from jax.interpreters import mlir
from jaxlib.mlir import ir
from jaxlib.mlir.dialects import stablehlo
from mujoco import mjx
from mujoco.mjx._src import collision_driver as _mjx_collision_driver
from mujoco.mjx._src import collision_primitive as _mjx_primitive
from mujoco.mjx._src import math as _mjx_math
from mujoco.mjx._src.types import GeomType as _GeomType

MODELS = ("reference", "brax")
# the reference models, shipped with this package (assets/PROVENANCE.md)
ASSETS = pathlib.Path(__file__).resolve().parent / "assets"
# brax's copies of the gym models (brax is a dependency; only its assets are used)
BRAX_ASSETS = importlib.resources.files("brax") / "envs" / "assets"

_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
_INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}

PHYSICS_SCOPE = "hyperjax_mjx_physics"  # the XLA-metadata key that marks the envs' physics


def physics_scope():
    """A context whose traced operations carry the XLA metadata `PHYSICS_SCOPE`; Cholesky
    factorisations traced in it lower to XLA's op on the CPU (module docstring)."""
    return set_xla_metadata(**{PHYSICS_SCOPE: "1"})


def _install_scoped_cpu_cholesky() -> None:
    """Register a CPU lowering of `cholesky_p` that uses `stablehlo.cholesky` inside `PHYSICS_SCOPE`
    and jaxlib's own CPU rule elsewhere (idempotent)."""
    prim = jax.lax.linalg.cholesky_p
    entry = _mlir_internal._platform_specific_lowerings["cpu"].get(prim)
    if entry is None or getattr(entry.rule, "_hyperjax_scoped", False):
        return
    default = entry.rule

    def lower(ctx, x, **params):
        metadata = getattr(ctx.jaxpr_eqn_ctx, "xla_metadata", None) or {}
        if PHYSICS_SCOPE in metadata:
            return [stablehlo.cholesky(x, lower=ir.BoolAttr.get(True))]
        return default(ctx, x, **params)

    lower._hyperjax_scoped = True
    mlir.register_lowering(prim, lower, platform="cpu")


_install_scoped_cpu_cholesky()


class Physics(NamedTuple):
    """One robot's model and solver options under one `model` choice."""

    source: str  # "reference" (assets/) or "brax" (brax's assets)
    xml: str
    solver: str  # "newton" | "cg"
    iterations: int
    ls_iterations: int
    eulerdamp: bool  # implicit damping in Euler steps (MuJoCo's default: on)
    integrator: str | None  # "euler" | "rk4"; None: the XML's own
    cone: str | None = None  # "pyramidal" | "elliptic"; None: the XML's own


# Reference: the XML's integrator and options, except the iteration caps: 10 Newton / 10 line-search
# iterations for cheetah, walker and humanoid and 6 / 6 for the ant, where the XMLs have MuJoCo's 100 / 50
# (the humanoid's 50 iterations). Under vmap the Newton loop runs until every env of the batch has converged
# or the cap is reached and the line search always runs to its cap, so the caps bound what every physics
# step costs; at these caps one env step agrees with native MuJoCo at the XML's own caps
# (tests/test_mujoco_physics.py, which states the tolerances). The ant's 6 / 6 and the humanoid's 10 / 10
# are the lowest caps whose teacher-forced steps equal those at 10 / 10 and 50 / 50 (BENCHMARKS.md has the
# check, `benchmarks/solver_caps.py`).
# brax: what brax's backend='mjx' env of the robot uses (brax's ant.py / humanoid.py override solver
# options; half_cheetah.py / walker2d.py keep the XML's `iterations="4"`), with a line-search cap of
# 10 for cheetah/walker (same physics).
PHYSICS: dict[tuple[str, str], Physics] = {
    ("half_cheetah", "reference"): Physics("reference", "half_cheetah.xml", "newton", 10, 10, True, None),
    ("walker2d", "reference"): Physics("reference", "walker2d_varibad.xml", "newton", 10, 10, True, None),
    ("ant", "reference"): Physics("reference", "ant.xml", "newton", 6, 6, True, None),
    ("humanoid", "reference"): Physics("reference", "humanoid.xml", "newton", 10, 10, True, None),
    ("half_cheetah", "brax"): Physics("brax", "half_cheetah.xml", "newton", 4, 10, True, None),
    ("walker2d", "brax"): Physics("brax", "walker2d.xml", "newton", 4, 10, True, None),
    ("ant", "brax"): Physics("brax", "ant.xml", "newton", 1, 4, False, None),
    ("humanoid", "brax"): Physics("brax", "humanoid.xml", "newton", 1, 4, False, None),
}


def xml_path(physics: Physics) -> str:
    return str((ASSETS if physics.source == "reference" else BRAX_ASSETS) / physics.xml)


class MjxState(NamedTuple):
    """Per-env state. Everything else MuJoCo needs is constant (see module docstring)."""

    qpos: jax.Array  # (nq,)
    qvel: jax.Array  # (nv,)
    qacc_warmstart: jax.Array  # (nv,) the constraint solver's warm start, carried like MuJoCo does
    track: jax.Array  # (2,) xy of the point whose velocity is rewarded, as of the last forward pass; zeros if unused
    # (never (0,): orbax cannot checkpoint zero-size arrays)
    task: Any  # the task parameters (a pytree of arrays)


@contextlib.contextmanager
def quiet_mujoco_compiler():
    """Route MuJoCo's warnings to Python's while loading models.

    brax's half_cheetah.xml uses the deprecated (still working) compiler attribute `settotalmass`;
    MuJoCo's default handler would print that and append it to MUJOCO_LOG.TXT in the working
    directory on every load. We drop that one message and forward any other as a Python warning.
    """
    previous = mujoco.get_mju_user_warning()

    def handler(msg: str) -> None:
        if "settotalmass" not in msg:
            warnings.warn(f"MuJoCo: {msg}", stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def mj_model(physics: Physics) -> mujoco.MjModel:
    """A fresh native `MjModel` with the given options (the one `compiled` puts on device)."""
    with quiet_mujoco_compiler():
        m = mujoco.MjModel.from_xml_path(xml_path(physics))
    m.opt.solver = _SOLVERS[physics.solver]
    m.opt.iterations = physics.iterations
    m.opt.ls_iterations = physics.ls_iterations
    if physics.integrator is not None:
        m.opt.integrator = _INTEGRATORS[physics.integrator]
    if physics.cone is not None:
        m.opt.cone = _CONES[physics.cone]
    if physics.eulerdamp:
        m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    else:
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    return m


class Compiled(NamedTuple):
    """What a task needs from its model: the native model (read-only!), the MJX model and a Data template."""

    mj: mujoco.MjModel
    mx: mjx.Model
    data0: mjx.Data
    qpos0: np.ndarray  # float32
    ctrl_lo: np.ndarray  # float32 (nu,)
    ctrl_hi: np.ndarray
    timestep: float


@functools.cache
def compiled(physics: Physics) -> Compiled:
    """Build (once per distinct setting) the MJX model and an `mjx.Data` template for it."""
    m = mj_model(physics)
    with jax.ensure_compile_time_eval():  # first use may happen inside a trace: build concrete arrays
        mx = mjx.put_model(m, impl="jax")
        data0 = mjx.make_data(mx)
    lo, hi = m.actuator_ctrlrange.T.astype(np.float32)
    return Compiled(m, mx, data0, m.qpos0.astype(np.float32), lo, hi, float(m.opt.timestep))


@dataclass(frozen=True)
class MjxTask:
    """What every MJX task dataclass shares: the model it simulates and the overrides of its physics options
    (None: the model's setting from `PHYSICS`). Subclasses define the class attribute `robot` and the field
    `frame_skip`."""

    model: str = "reference"  # "reference": the model VariBAD ran | "brax": brax's copy, for speed studies
    solver: str | None = None
    iterations: int | None = None
    ls_iterations: int | None = None
    eulerdamp: bool | None = None
    integrator: str | None = None
    cone: str | None = None

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r} for {type(self).__name__}; valid: {', '.join(MODELS)}")
        if self.solver is not None and self.solver not in _SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; MJX implements: {', '.join(_SOLVERS)}")
        if self.integrator is not None and self.integrator not in _INTEGRATORS:
            raise ValueError(f"unknown integrator {self.integrator!r}; valid: {', '.join(_INTEGRATORS)}")
        if self.cone is not None and self.cone not in _CONES:
            raise ValueError(f"unknown cone {self.cone!r}; valid: {', '.join(_CONES)}")

    @property
    def physics(self) -> Physics:
        """The resolved model and options: `PHYSICS[robot, model]` with this task's overrides."""
        p = PHYSICS[self.robot, self.model]
        fields = ("solver", "iterations", "ls_iterations", "eulerdamp", "integrator", "cone")
        over = {f: getattr(self, f) for f in fields}
        return p._replace(**{f: v for f, v in over.items() if v is not None})

    @property
    def compiled(self) -> Compiled:
        return compiled(self.physics)

    @property
    def dt(self) -> float:
        return self.compiled.timestep * self.frame_skip


def ctrl_of(c: Compiled, action: jax.Array) -> jax.Array:
    """The affine map [-1, 1] -> ctrlrange applied to the raw (unclipped) action: what the reference
    writes into `data.ctrl` and charges control cost on."""
    a = action.astype(jnp.float32)
    return c.ctrl_lo + (a + 1.0) * (0.5 * (c.ctrl_hi - c.ctrl_lo))


def clip_ctrl(c: Compiled, ctrl: jax.Array) -> jax.Array:
    """The ctrl the simulator applies: clamped to the actuators' ctrlrange (MuJoCo's ctrllimited)."""
    return jnp.clip(ctrl, c.ctrl_lo, c.ctrl_hi)


@_mjx_primitive.collider(ncon=2)
def _plane_capsule_mujoco(plane, cap):
    """Plane-capsule contacts (a sphere-plane test at each end of the segment) with MuJoCo's contact frame
    (`mjc_PlaneCapsule` + `mju_makeFrame`): first tangent = the capsule axis made orthogonal to the normal,
    whatever its angle to the normal. MJX 3.17's `plane_capsule` switches to a fixed world axis when the
    axis is within 30 degrees of the normal, which turns the pyramidal friction cone of a steep leg's
    touch-down (the ant's; its measured effect is in BENCHMARKS.md)."""
    n, axis = plane.mat[:, 2], cap.mat[:, 2]
    t = axis - n * jnp.dot(n, axis)
    norm = jnp.linalg.norm(t)
    t = jnp.where(norm > 1e-6, t / jnp.maximum(norm, 1e-6), jnp.array([1.0, 0.0, 0.0]))  # mju_normalize3
    frame = jnp.stack([n, t, jnp.cross(n, t)])
    ends = [_mjx_primitive._plane_sphere(n, plane.pos, cap.pos + s * axis * cap.size[1], cap.size[0]) for s in (1, -1)]
    dists, points = zip(*ends, strict=True)
    return jnp.stack(dists), jnp.stack(points), jnp.stack([frame, frame])


@contextlib.contextmanager
def mujoco_contact_frames():
    """While MJX is traced inside: plane-capsule contacts get MuJoCo's frames (`_plane_capsule_mujoco`).
    MJX looks its collision functions up at trace time; the swap is undone on leaving, so other MJX users in
    the process (brax's own envs) keep MJX's."""
    table = _mjx_collision_driver._COLLISION_FUNC
    key = (_GeomType.PLANE, _GeomType.CAPSULE)
    previous = table[key]
    table[key] = _plane_capsule_mujoco
    try:
        yield
    finally:
        table[key] = previous


_RK4_A = (0.0, 0.5, 0.5, 1.0)  # the classic tableau: stage i evaluates at the state advanced by A[i] h along stage i-1
_RK4_B = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


def _qpos_rate(mx: mjx.Model, q: jax.Array, v: jax.Array) -> jax.Array:
    """dq/dt in qpos coordinates at (q, v): the velocity for slide, hinge and free-joint position coordinates,
    q (0, w) / 2 for each joint quaternion (free and ball joints) turning at body-frame angular velocity w."""
    rate = jnp.zeros_like(q)
    for typ, qadr, dadr in zip(mx.jnt_type.tolist(), mx.jnt_qposadr.tolist(), mx.jnt_dofadr.tolist(), strict=True):
        if typ in (mujoco.mjtJoint.mjJNT_HINGE.value, mujoco.mjtJoint.mjJNT_SLIDE.value):
            rate = rate.at[qadr].set(v[dadr])
            continue
        if typ == mujoco.mjtJoint.mjJNT_FREE.value:
            rate = rate.at[qadr:qadr + 3].set(v[dadr:dadr + 3])
            qadr, dadr = qadr + 3, dadr + 3
        rate = rate.at[qadr:qadr + 4].set(0.5 * _mjx_math.quat_mul_axis(q[qadr:qadr + 4], v[dadr:dadr + 3]))
    return rate


def _advance_qpos(mx: mjx.Model, q0: jax.Array, dt, rate: jax.Array) -> jax.Array:
    """q0 + dt * rate, each joint quaternion normalised afterwards."""
    q = q0 + dt * rate
    for typ, qadr in zip(mx.jnt_type.tolist(), mx.jnt_qposadr.tolist(), strict=True):
        if typ in (mujoco.mjtJoint.mjJNT_FREE.value, mujoco.mjtJoint.mjJNT_BALL.value):
            qadr += 3 if typ == mujoco.mjtJoint.mjJNT_FREE.value else 0
            q = q.at[qadr:qadr + 4].set(q[qadr:qadr + 4] / jnp.linalg.norm(q[qadr:qadr + 4]))
    return q


def _rk4_step(mx: mjx.Model, d: mjx.Data) -> mjx.Data:
    """One RK4 physics step as MuJoCo 4 integrates it: MJX's forward passes, with each joint quaternion
    integrated by the RK4 tableau on its derivative q (0, w) / 2 and normalised. MJX 3.17's `rungekutta4`
    rotates by the exponential map of the weighted angular velocities instead, which the ant's stiff
    touch-downs amplify into visible differences from native (`benchmarks/rk4_orientation.py`; figures in
    BENCHMARKS.md). The four stages are one `lax.scan`, so the forward pass (the bulk of the program) is
    compiled once, not four times. Models without activations only."""
    if mx.na:
        raise NotImplementedError("_rk4_step: models with activations")
    h = mx.opt.timestep
    q0, v0 = d.qpos, d.qvel

    def stage(carry, coeffs):
        d, rate, qacc, rate_sum, qacc_sum = carry
        a, b, first = coeffs
        q = jnp.where(first, q0, _advance_qpos(mx, q0, a * h, rate))  # stage 1 at the step's own state
        d = mjx.forward(mx, d.replace(qpos=q, qvel=jnp.where(first, v0, v0 + a * h * qacc)))
        rate = _qpos_rate(mx, q, d.qvel)
        return (d, rate, d.qacc, rate_sum + b * rate, qacc_sum + b * d.qacc), None

    zq, zv = jnp.zeros_like(q0), jnp.zeros_like(v0)
    coeffs = (jnp.array(_RK4_A, q0.dtype), jnp.array(_RK4_B, q0.dtype), jnp.arange(4) == 0)
    (d, _, _, rate_sum, qacc_sum), _ = jax.lax.scan(stage, (d, zq, zv, zq, zv), coeffs)
    return d.replace(qpos=_advance_qpos(mx, q0, h, rate_sum), qvel=v0 + h * qacc_sum, qacc_warmstart=d.qacc,
                     time=d.time + h)


def simulate(mx: mjx.Model, data0: mjx.Data, state: MjxState, ctrl: jax.Array, frame_skip: int) -> mjx.Data:
    """`frame_skip` MuJoCo steps from `state` under constant `ctrl` (clamped here to the ctrlrange), with
    MuJoCo's plane-capsule contact frames and, for RK4 models, MuJoCo's quaternion integration (`_rk4_step`);
    returns the final Data."""
    rk4 = int(mx.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
    step = functools.partial(_rk4_step if rk4 else mjx.step, mx)
    with physics_scope(), mujoco_contact_frames():
        ctrl = jnp.clip(ctrl, mx.actuator_ctrlrange[:, 0], mx.actuator_ctrlrange[:, 1])
        d = data0.replace(qpos=state.qpos, qvel=state.qvel, qacc_warmstart=state.qacc_warmstart, ctrl=ctrl)
        d, _ = jax.lax.scan(lambda d, _: (step(d), None), d, None, length=frame_skip)
    return d


def cfrc_ext(mx: mjx.Model, d: mjx.Data) -> jax.Array:
    """(nbody, 6) external (contact) forces of the Data's forward pass, as MuJoCo's rnePostConstraint."""
    with physics_scope():
        return mjx.rne_postconstraint(mx, d)._impl.cfrc_ext


def reset_qpos_qvel(key: jax.Array, qpos0: np.ndarray, nv: int, scale: float, vel_noise: str):
    """gym-style reset noise: qpos0 + U(-scale, scale); qvel U(-scale, scale) or scale * N(0, 1)."""
    k1, k2 = jax.random.split(key)
    qpos = jnp.asarray(qpos0) + jax.random.uniform(k1, qpos0.shape, jnp.float32, -scale, scale)
    if vel_noise == "uniform":
        qvel = jax.random.uniform(k2, (nv,), jnp.float32, -scale, scale)
    else:
        qvel = scale * jax.random.normal(k2, (nv,), jnp.float32)
    return qpos, qvel


def new_state(qpos, qvel, nv: int, track, task) -> MjxState:
    return MjxState(qpos, qvel, jnp.zeros(nv, jnp.float32), track, task)


def from_data(d: mjx.Data, track, task) -> MjxState:
    return MjxState(d.qpos, d.qvel, d.qacc_warmstart, track, task)
