"""Shared plumbing of the MuJoCo task distributions: models, physics settings, lean MJX stepping.

Shape (MuJoCo-Playground-like, no brax `PipelineEnv`): each task is a frozen dataclass of static
settings; the compiled `mjx.Model` is built once per distinct setting (cached, so the dataclass
stays hashable and closes over jitted functions) and every env method is a pure function of
(key, state, action).

Models
    The MJCF files are the gym models as shipped inside the installed brax package
    (`brax/envs/assets/*.xml`), read via `importlib.resources`; nothing is copied into this repo.
    Timesteps in those files equal gym's (cheetah 0.01, walker 0.002, ant 0.01, humanoid 0.003).
    brax's copies differ from gym's in collision filtering, fewer geoms touch the floor (ant and
    humanoid: only the feet; walker: torso and feet; cheetah: head, thighs and feet, not torso and
    shins), which keeps MJX's contact work small; and brax's walker2d.xml dropped the rootz joint's
    `ref`, shifting qpos[1] by 1.25 (handled in `walker_params`).

Solver settings (the deliberate choice)
    Start from what brax's own `backend='mjx'` env of the same robot uses (brax's ant.py /
    humanoid.py override `opt.solver/iterations/ls_iterations/disableflags` for mjx; half_cheetah.py
    / walker2d.py keep the XML's `<option iterations="4"/>` and MuJoCo's defaults), with one change:

    ============ ======== ========== ============================ ===========================
    robot        solver   iterations ls_iterations                EULERDAMP (implicit damping)
    ============ ======== ========== ============================ ===========================
    half_cheetah Newton   4          10 (brax: 50, the default)   on (MuJoCo default)
    walker2d     Newton   4          10 (brax: 50, the default)   on (MuJoCo default)
    ant          Newton   1          4                            disabled
    humanoid     Newton   1          4                            disabled
    ============ ======== ========== ============================ ===========================

    Why 10 line-search iterations instead of 50 for cheetah/walker: under `vmap` MJX's solver and
    line-search `while_loop`s run until the slowest env of the batch stops, so the cap is paid
    by everyone; 10 made the vmapped cheetah ~3x faster on CPU (128 envs), and the physics is the
    same: from states of random-action trajectories with contacts, one env step at ls 10 agrees
    with native MuJoCo at brax's ls 50 to <= 1.2e-5 relative in qvel (tests/test_mujoco_tasks.py
    checks this). We keep 4 iterations and implicit damping for them: brax's ant/humanoid setting
    (1 iteration, 4 line-search iterations, EULERDAMP off) would make the vmapped cheetah another
    ~3-4x faster (~10x over brax's cheetah setting) but changes its physics: one-step qvel
    differences relative to max |qvel| up to ~30 % on the cheetah's contact-free steps (from
    dropping implicit damping) and ~70 % on its contact steps, ~90 % for the walker; the
    reference ran converged MuJoCo. For ant and humanoid we keep brax's fast setting, which brax
    trains with; its contact solves are not converged (touch-down steps differ from a converged
    solve, and from native MuJoCo at the same setting, by up to ~20 % in qvel; contact-free steps
    agree to float32 precision). Every setting is a field of the task dataclasses
    (`solver, iterations, ls_iterations, eulerdamp`), e.g. `make("ant_dir", iterations=4,
    ls_iterations=10)` for converged contacts (tested against native MuJoCo); the benchmark runs brax's env at
    exactly our settings (`brax.envs...sys.tree_replace`), so ours-vs-brax compares
    implementations at equal physics. Euler integration and pyramidal cones as in brax (XML /
    MuJoCo defaults).

State and the "lagged" quantities
    The env state holds only the dynamic MuJoCo state that `mjx.step` reads (qpos, qvel,
    qacc_warmstart; ctrl is set from the action, time/act/mocap are unused by these models) plus
    the task and, where a reward needs it, the tracked position of the previous step. Each
    `step` rebuilds an `mjx.Data` from a constant template, runs `frame_skip` `mjx.step`s in a
    `lax.scan`, and keeps only those arrays: the trial wrapper's per-leaf `where` (auto-reset) then
    touches a few dozen floats per env instead of a whole `mjx.Data`.

    Like gym with mujoco-py (and gymnasium), quantities that come out of MuJoCo's forward pass
    (`xpos`, `xipos`, `cinert`, `cvel`, `qfrc_actuator`, `cfrc_ext`) are read after `mj_step`, i.e.
    they belong to the forward pass at the start of the last substep (one substep behind qpos).
    We reproduce that exactly: after the last `mjx.step` the Data still holds that forward pass,
    and `mjx.rne_postconstraint` (which fills `cfrc_ext`, as mj_forward did in MuJoCo 1.31/1.50,
    which VariBAD's README prescribes; MuJoCo >= 2.0 skips it unless a sensor needs it) is run on it
    once per env step where a task needs contact forces.

Cholesky on the CPU
    MJX factorises small dense matrices with `jax.scipy.linalg.cho_factor` (the mass matrix, the
    Newton solver's Hessian, the implicit-damping system), and one `mjx.step` can run two of them
    at once. jaxlib 0.10's CPU Cholesky (LAPACK potrf) splits a large batch over XLA's intra-op
    thread pool and blocks its pool thread until the pieces are done; with as many factorisations
    in flight as the pool has threads (two on a 2-core machine), no thread is left to run the
    pieces and the process hangs for good (seen: a vmapped cheetah step at 1024+ envs on 2 cores).
    So on the CPU this module lowers Cholesky to XLA's own `stablehlo.cholesky` op, which XLA
    expands into plain loops (`use_xla_cholesky_on_cpu`). Its price on a 2-core CPU: 23-30% of
    the cheetah's raw physics throughput at 128-512 envs, ~12% of a whole `cheetah_dir_bias` run
    at 256 envs (BENCHMARKS.md). The GPU keeps cuSOLVER.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.resources
import warnings
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.interpreters import mlir
from jaxlib.mlir import ir
from jaxlib.mlir.dialects import stablehlo
from mujoco import mjx

# Where brax keeps the gym MJCF files (brax is a dependency of the project; only its assets are used).
ASSETS = importlib.resources.files("brax") / "envs" / "assets"

_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}


def use_xla_cholesky_on_cpu() -> None:
    """Lower `jax.lax.linalg.cholesky_p` on the CPU to XLA's Cholesky op instead of jaxlib's LAPACK
    call, whose batch fan-out can deadlock XLA's CPU thread pool (module docstring). Applies to the
    whole process from import on; other platforms are untouched."""

    def lower(ctx, x):
        del ctx
        return [stablehlo.cholesky(x, lower=ir.BoolAttr.get(True))]

    mlir.register_lowering(jax.lax.linalg.cholesky_p, lower, platform="cpu")


use_xla_cholesky_on_cpu()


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


def mj_model(xml: str, solver: str, iterations: int, ls_iterations: int, eulerdamp: bool) -> mujoco.MjModel:
    """A fresh native `MjModel` with the given solver options (the one `compiled` puts on device)."""
    with quiet_mujoco_compiler():
        m = mujoco.MjModel.from_xml_path(str(ASSETS / xml))
    m.opt.solver = _SOLVERS[solver]
    m.opt.iterations = iterations
    m.opt.ls_iterations = ls_iterations
    if eulerdamp:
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
def compiled(xml: str, solver: str, iterations: int, ls_iterations: int, eulerdamp: bool) -> Compiled:
    """Build (once per distinct setting) the MJX model and an `mjx.Data` template for it."""
    m = mj_model(xml, solver, iterations, ls_iterations, eulerdamp)
    with jax.ensure_compile_time_eval():  # first use may happen inside a trace: build concrete arrays
        mx = mjx.put_model(m, impl="jax")
        data0 = mjx.make_data(mx)
    lo, hi = m.actuator_ctrlrange.T.astype(np.float32)
    return Compiled(m, mx, data0, m.qpos0.astype(np.float32), lo, hi, float(m.opt.timestep))


class MjxTask:
    """What every MJX task dataclass shares: its compiled model (from the fields xml, solver,
    iterations, ls_iterations, eulerdamp) and its control timestep (frame_skip physics steps)."""

    @property
    def compiled(self) -> Compiled:
        return compiled(self.xml, self.solver, self.iterations, self.ls_iterations, self.eulerdamp)

    @property
    def dt(self) -> float:
        return self.compiled.timestep * self.frame_skip


def scale_action(c: Compiled, action: jax.Array) -> jax.Array:
    """[-1, 1] (clipped) -> the actuators' ctrlrange."""
    a = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
    return c.ctrl_lo + (a + 1.0) * (0.5 * (c.ctrl_hi - c.ctrl_lo))


def simulate(mx: mjx.Model, data0: mjx.Data, state: MjxState, ctrl: jax.Array, frame_skip: int) -> mjx.Data:
    """`frame_skip` MuJoCo steps from `state` under constant `ctrl`; returns the final Data."""
    d = data0.replace(qpos=state.qpos, qvel=state.qvel, qacc_warmstart=state.qacc_warmstart, ctrl=ctrl)
    d, _ = jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d, None, length=frame_skip)
    return d


def cfrc_ext(mx: mjx.Model, d: mjx.Data) -> jax.Array:
    """(nbody, 6) external (contact) forces of the Data's forward pass, as MuJoCo's rnePostConstraint."""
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
