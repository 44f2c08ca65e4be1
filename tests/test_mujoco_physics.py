"""The MuJoCo tasks' default ("reference") physics against native MuJoCo on the same model.

Native side: `mujoco.MjModel` from the same XML file, float64, `mj_step`, with the XML's own options
(set up here, independently of envs/mujoco/base.py). Exception, stated: humanoid.xml asks for PGS
(50 iterations), which MJX lacks; ours uses Newton, and the native reference here is the XML with
its solver switched to Newton (the same switch is measured against PGS in the slow test).

Contact frames and RK4: MJX 3.17 orients a plane-capsule contact's tangents by a fixed world axis where the
capsule is within 30 degrees of the normal, MuJoCo by the capsule's axis, and its RK4 rotates free joints by the
exponential map where MuJoCo 4 integrates the quaternion's derivative; both changed the ant's touch-down steps
(BENCHMARKS.md). The tasks use MuJoCo's frames (`base.mujoco_contact_frames`, checked contact by contact in
`test_plane_capsule_frames_are_mujocos`) and MuJoCo's quaternion integration (`base._rk4_step`, checked on free,
ball and hinge joints in `test_rk4_integrates_free_and_ball_joint_quaternions_as_mujoco`), and every step is held
to the tight tolerances. A step counts as a contact step where any forward pass of it had a
contact, RK4's intermediate stages included (`native_step`): a stage can touch the floor where no substep
start does.

Teacher-forced checks: a native trajectory under random actions (raw N(0, 1) samples, as VariBAD's
initial Gaussian policy passes them to its envs; MuJoCo clamps ctrl), and from each native state one
env step of ours (MJX, float32) on the same raw action. Tolerances: qpos 2e-4 absolute, qvel
2e-3 absolute + 2e-4 relative, reward 2e-3 (1 + |r|): float32 against float64 through a converged
contact solve; a step that differs by a solver that stopped early (brax's 1-iteration setting)
misses these by orders of magnitude (tests/test_mujoco_tasks.py measured up to 1.6 in qvel).

Float32's floor: at a few contact states a step is discontinuous below float32's resolution (a relative 2^-24
perturbation of qpos and qvel changed native's qvel by up to 0.24 on the humanoid; BENCHMARKS.md,
`benchmarks/float32_floor.py`). A contact step
that misses the tight tolerances passes only where either side, from its start so perturbed, reaches the other's
step within the tight tolerances (`at_float32s_floor`): the two took branches float32 cannot tell apart. Where a
step is continuous, such perturbations move it by about 1e-5 in qvel (measured), so the rule changes nothing
there: it admits a step only where a side jumps.

Distributions: episode lengths under random actions from each side's own states (ours rolls out
its own trajectories), compared by a two-sample KS test; the upside-down ant.

CPU budget: one jitted vmapped step per task at B envs (module cache), a few hundred steps.
"""

from __future__ import annotations

import copy
import filecmp
import importlib.resources

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hyperjax_envs import make
from hyperjax_envs.mujoco import MjxState, base
from scipy import stats

OWN = importlib.resources.files("hyperjax_envs.mujoco") / "assets"
XML = {
    "cheetah_dir": "half_cheetah.xml",
    "walker_params": "walker2d_varibad.xml",
    "ant_dir": "ant.xml",
    "humanoid_dir": "humanoid.xml",
}
NAMES = list(XML)
B = 16  # envs per batched call (one compiled step per task serves every test here)


# ----------------------------------------------------------------------------- native reference


def native_model(name: str, task=None, solver: str = "newton", cone: str | None = None) -> mujoco.MjModel:
    """The XML as MuJoCo compiles it; only humanoid's PGS is replaced (by `solver`), and the cone if given."""
    with base.quiet_mujoco_compiler():
        m = mujoco.MjModel.from_xml_path(str(OWN / XML[name]))
    if cone is not None:
        m.opt.cone = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}[cone]
    if name == "humanoid_dir":
        m.opt.solver = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "pgs": mujoco.mjtSolver.mjSOL_PGS}[solver]
    if name == "walker_params" and task is not None:
        for field in ("body_mass", "body_inertia", "geom_friction", "dof_damping"):
            getattr(m, field)[:] = np.asarray(getattr(task, field), np.float64)
    return m


def body(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def cfrc_ext(m, d):
    e = copy.copy(d)
    mujoco.mj_rnePostConstraint(m, e)
    return e.cfrc_ext


def tracked_xy(name, m, d):
    if name == "ant_dir":
        return d.xpos[body(m, "torso")][:2].copy()
    if name == "humanoid_dir":
        return ((m.body_mass[:, None] * d.xipos).sum(0) / m.body_mass.sum())[:2]
    return np.zeros(2)


def ref_reward_done(name, m, d0, d1, a, task, frame_skip):
    """VariBAD's reward and termination on native states; `a` the raw action."""
    a = np.asarray(a, np.float64)
    dt = m.opt.timestep * frame_skip
    if name == "cheetah_dir":
        return float(task.direction) * (d1.qpos[0] - d0.qpos[0]) / dt - 0.05 * np.sum(a**2), False
    if name == "walker_params":
        height, angle = d1.qpos[1], d1.qpos[2]
        r = (d1.qpos[0] - d0.qpos[0]) / dt + 1.0 - 1e-3 * np.sum(a**2)
        return r, not (0.8 < height < 2.0 and -1.0 < angle < 1.0)
    th = float(task.angle)
    direction = np.array([np.cos(th), np.sin(th)])
    disp = tracked_xy(name, m, d1) - tracked_xy(name, m, d0)
    if name == "ant_dir":
        contact = 0.5e-3 * np.sum(np.clip(cfrc_ext(m, d1), -1, 1) ** 2)
        r = disp / dt @ direction - 0.5 * np.sum(a**2) - contact + 1.0
        return r, not (np.isfinite(d1.qpos).all() and 0.2 <= d1.qpos[2] <= 1.0)
    impact = min(0.5e-6 * np.sum(cfrc_ext(m, d1) ** 2), 10.0)
    r = 0.25 * direction @ disp / m.opt.timestep - 0.1 * np.sum(d1.ctrl**2) - impact + 5.0
    return r, bool(d1.qpos[2] < 1.0 or d1.qpos[2] > 2.0)


def native_step(m, d, a, frame_skip):
    """One env step: ctrl = the raw action mapped to the ctrlrange (MuJoCo clamps it). Returns whether any
    forward pass of the step had a contact, RK4's intermediate stages included: MuJoCo calls the control
    callback in every forward pass, after collision detection (a stage can touch where no substep start
    does)."""
    lo, hi = m.actuator_ctrlrange.T
    d.ctrl[:] = lo + (np.asarray(a, np.float64) + 1.0) * 0.5 * (hi - lo)
    seen = []
    mujoco.set_mjcb_control(lambda _m, data: seen.append(data.ncon))
    try:
        for _ in range(frame_skip):
            mujoco.mj_step(m, d)
    finally:
        mujoco.set_mjcb_control(None)
    return max(seen, default=0) > 0


# ----------------------------------------------------------------------------- ours, batched

_CACHE: dict = {}


def batched(name: str, **kwargs):
    """(env, step, reset): jitted vmapped over B envs, one compile per distinct setting."""
    key = (name, tuple(sorted(kwargs.items())))
    if key not in _CACHE:
        env = make(name, **kwargs)
        step = jax.jit(jax.vmap(env.step, in_axes=(None, 0, 0)))
        reset = jax.jit(jax.vmap(env.reset))
        _CACHE[key] = (env, step, reset)
    return _CACHE[key]


def stack_states(states):
    return jax.tree.map(lambda *x: jnp.stack(x), *states)


def our_state(name, m, task, d0, qpos, qvel):
    """Our env state at native state `d0` with the given qpos and qvel."""
    return MjxState(jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32),
                    jnp.asarray(d0.qacc_warmstart, jnp.float32), jnp.asarray(tracked_xy(name, m, d0), jnp.float32),
                    task)


def teacher_forced(name, n_steps, seed, solver="newton", **env_kwargs):
    """Native trajectory of n_steps (B per call) and ours from each of its states. Returns records."""
    env, step, reset = batched(name, **env_kwargs)
    key = jax.random.PRNGKey(seed)
    task = env.sample_task(key)
    m = native_model(name, task, solver, env_kwargs.get("cone"))
    d = mujoco.MjData(m)
    s0, _ = reset(jax.random.split(key, B), stack_states([task] * B))
    d.qpos[:], d.qvel[:] = np.asarray(s0.qpos[0]), np.asarray(s0.qvel[0])
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(seed)
    records = []
    for _ in range(n_steps // B):
        ins, outs = [], []
        for _ in range(B):
            a = rng.standard_normal(m.nu).astype(np.float32)
            d0 = copy.copy(d)
            contact = native_step(m, d, a, env.frame_skip)
            ins.append((d0, a))
            outs.append((copy.copy(d), contact))
        state = stack_states([our_state(name, m, task, d0, d0.qpos, d0.qvel) for d0, _ in ins])
        new, obs, reward, term = step(key, state, jnp.asarray(np.stack([a for _, a in ins])))
        for i, ((d0, a), (d1, contact)) in enumerate(zip(ins, outs, strict=True)):
            r, done = ref_reward_done(name, m, d0, d1, a, task, env.frame_skip)
            records.append(
                dict(
                    qpos=(np.asarray(new.qpos[i]), d1.qpos.copy()),
                    qvel=(np.asarray(new.qvel[i]), d1.qvel.copy()),
                    reward=(float(reward[i]), r),
                    done=(bool(term[i]), done),
                    contact=contact,
                    start=(name, m, task, env.frame_skip, d0, a, env_kwargs),  # what the step started from
                )
            )
        if not np.isfinite(d.qvel).all():
            break
    return records


FIELDS = ("qpos", "qvel", "reward", "done")  # a record's quantities, each an (ours, native) pair
# The tight tolerances on |ours - native|, from native's value; done must be equal.
TIGHT = {
    "qpos": lambda native: 2e-4,
    "qvel": lambda native: 2e-3 + 2e-4 * np.abs(native),
    "reward": lambda native: 2e-3 * (1 + np.abs(native)),
}


def misses(rec, ref=None) -> list[str]:
    """How our step misses the tight tolerances (`TIGHT`) of native's (or of `ref`, a native (qpos, qvel,
    reward, done) in its place): one line per quantity missed, naming its worst entry, the difference and the
    tolerance there, and how many entries miss; empty where the step is tight. A NaN difference misses."""
    native = dict(zip(FIELDS, ref, strict=True)) if ref is not None else {k: rec[k][1] for k in FIELDS}
    out = []
    for k, tolerance in TIGHT.items():
        n = np.atleast_1d(np.asarray(native[k], np.float64))
        diff = np.abs(np.atleast_1d(rec[k][0]) - n)
        tol = np.broadcast_to(tolerance(n), diff.shape)
        bad = np.flatnonzero(~(diff <= tol))
        if bad.size:
            j = bad[np.argmax(diff[bad] - tol[bad])]
            entry = f"[{j}] ({bad.size} of {diff.size} miss)" if diff.size > 1 else ""
            out.append(f"{k}{entry}: |ours - native| {diff[j]:.3g} > {tol[j]:.3g}")
    if rec["done"][0] != native["done"]:
        out.append(f"done: ours {rec['done'][0]}, native {native['done']}")
    return out


def tight(rec, ref=None) -> bool:
    """Whether our step is within the tight tolerances of native's (or of `ref`, as in `misses`)."""
    return not misses(rec, ref)


def with_ours(rec, step):
    """The record with our side replaced by `step`, one of our (qpos, qvel, reward, done): that step against
    native's."""
    return dict(rec, **{k: (ours, rec[k][1]) for k, ours in zip(FIELDS, step, strict=True)})


def perturbed_native(rec, eps, draws, seed=0):
    """Native steps from the record's start with qpos and qvel perturbed relatively by `eps` (Gaussian), as
    (qpos, qvel, reward, done) tuples."""
    name, m, task, frame_skip, d0, a, _ = rec["start"]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        d = copy.copy(d0)
        d.qpos[:] = d0.qpos * (1 + eps * rng.standard_normal(m.nq))
        d.qvel[:] = d0.qvel * (1 + eps * rng.standard_normal(m.nv))
        start = copy.copy(d)
        native_step(m, d, a, frame_skip)
        r, done = ref_reward_done(name, m, start, d, a, task, frame_skip)
        out.append((d.qpos.copy(), d.qvel.copy(), r, done))
    return out


FLOAT32 = 2.0**-24  # float32's relative resolution (half an ulp)


def perturbed_ours(rec, seed=0):
    """Our steps (one batched call of B) from the record's start with qpos and qvel perturbed relatively by one
    float32 ulp (2^-23, Gaussian), as (qpos, qvel, reward, done) tuples."""
    name, m, task, _, d0, a, env_kwargs = rec["start"]
    _, step, _ = batched(name, **env_kwargs)
    rng = np.random.default_rng(seed)
    ulp = 2.0**-23
    states = [our_state(name, m, task, d0, d0.qpos * (1 + ulp * rng.standard_normal(m.nq)),
                        d0.qvel * (1 + ulp * rng.standard_normal(m.nv))) for _ in range(B)]
    new, _, reward, term = step(jax.random.PRNGKey(seed), stack_states(states), jnp.asarray(np.stack([a] * B)))
    return [(np.asarray(new.qpos[i]), np.asarray(new.qvel[i]), float(reward[i]), bool(term[i])) for i in range(B)]


def at_float32s_floor(rec, draws=32) -> bool:
    """Whether, at float32's resolution of the step's start state, either side reaches the other's step: one
    of `draws` native steps from the start perturbed relatively by 2^-24 agrees tightly with ours, or one of B
    of ours from the start perturbed by one float32 ulp agrees tightly with native's. Where a step jumps under
    such a perturbation, float32 cannot tell its branches apart."""
    if any(tight(rec, ref) for ref in perturbed_native(rec, FLOAT32, draws)):
        return True
    return any(tight(with_ours(rec, step)) for step in perturbed_ours(rec))


def assert_agrees(records, name):
    """Tight agreement on every step. A contact step that misses the tight tolerances passes where either
    side's step from its start perturbed at float32's resolution agrees tightly with the other's
    (`at_float32s_floor`). Fails naming the step and how it misses (`misses`); returns the worst differences and
    how many steps passed at float32's floor."""
    assert sum(r["contact"] for r in records) >= 4, "the trajectory should exercise contacts"
    worst = {"qpos": 0.0, "qvel": 0.0, "reward": 0.0, "float32_floor": 0}
    for i, rec in enumerate(records):
        missed = misses(rec)
        if missed and rec["contact"] and at_float32s_floor(rec):
            worst["float32_floor"] += 1
        else:
            where = "a contact step not at float32's floor" if rec["contact"] else "no contact"
            assert not missed, f"{name} step {i} ({where}): " + "; ".join(missed)
        for k in ("qpos", "qvel", "reward"):
            o, ref = rec[k]
            worst[k] = max(worst[k], float(np.max(np.abs(np.asarray(o) - np.asarray(ref)))))
    return worst


def rollout_lengths(name, n_envs, seed, max_len=200):
    """Episode lengths under raw N(0, 1) actions: ours (B envs per call, own states) and native."""
    env, step, reset = batched(name)
    ours = []
    for c in range(n_envs // B):
        key = jax.random.PRNGKey(1000 * seed + c)
        keys = jax.random.split(key, B)
        state, _ = reset(keys, jax.vmap(env.sample_task)(keys))
        alive = np.ones(B, bool)
        length = np.full(B, max_len)
        for t in range(max_len):
            key, k = jax.random.split(key)
            state, _, _, term = step(k, state, jax.random.normal(k, (B, env.action_dim), jnp.float32))
            ended = alive & np.asarray(term)
            length[ended] = t + 1
            alive &= ~ended
            if not alive.any():
                break
        ours += length.tolist()
    native = []
    rng = np.random.default_rng(seed)
    for i in range(n_envs):
        task = env.sample_task(jax.random.PRNGKey(10_000 + i))
        m = native_model(name, task)
        d = mujoco.MjData(m)
        s0, _ = env.reset(jax.random.PRNGKey(20_000 + 97 * seed + i), task)
        d.qpos[:], d.qvel[:] = np.asarray(s0.qpos, np.float64), np.asarray(s0.qvel, np.float64)
        mujoco.mj_forward(m, d)
        n = max_len
        for t in range(max_len):
            d0 = copy.copy(d)
            a = rng.standard_normal(m.nu)
            native_step(m, d, a, env.frame_skip)
            if ref_reward_done(name, m, d0, d, a, task, env.frame_skip)[1]:
                n = t + 1
                break
        native.append(n)
    return np.array(ours), np.array(native)


# ----------------------------------------------------------------------------- the models


@pytest.mark.parametrize("name", ["cheetah_dir", "ant_dir", "humanoid_dir"])
def test_shipped_models_are_gymnasiums(name):
    """The shipped copies equal the XMLs of the installed gymnasium (assets/PROVENANCE.md)."""
    gym = pytest.importorskip("gymnasium")
    installed = importlib.resources.files(gym) / "envs" / "mujoco" / "assets" / XML[name]
    assert filecmp.cmp(str(OWN / XML[name]), str(installed), shallow=False)


def test_reference_models_keep_their_xml_options():
    """Default model = the XML's own integrator, timestep, contact filtering and margins."""
    expect = {  # (integrator, timestep, frame_skip) of the reference
        "cheetah_dir": (mujoco.mjtIntegrator.mjINT_EULER, 0.01, 5),
        "walker_params": (mujoco.mjtIntegrator.mjINT_RK4, 0.004, 4),
        "ant_dir": (mujoco.mjtIntegrator.mjINT_RK4, 0.01, 5),
        "humanoid_dir": (mujoco.mjtIntegrator.mjINT_RK4, 0.003, 5),
    }
    for name in NAMES:
        env = make(name)
        assert env.model == "reference"
        m, ref = env.compiled.mj, native_model(name)
        integrator, timestep, frame_skip = expect[name]
        assert m.opt.integrator == ref.opt.integrator == integrator
        assert m.opt.timestep == ref.opt.timestep == timestep and env.frame_skip == frame_skip
        assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
        for field in ("geom_contype", "geom_conaffinity", "geom_condim", "geom_margin", "geom_friction", "body_mass"):
            np.testing.assert_array_equal(getattr(m, field), getattr(ref, field), err_msg=f"{name} {field}")
        assert env.compiled.mx.opt.integrator == integrator
    assert make("walker_params").dt == pytest.approx(0.016)  # VariBAD's walker: 4 x 0.004 s
    # all geoms of the reference ant may touch the floor (brax's: only four foot spheres)
    ant, brax_ant = make("ant_dir").compiled.mj, make("ant_dir", model="brax").compiled.mj
    assert (ant.geom_contype[1:] > 0).all() and ant.geom_margin[1:].min() == pytest.approx(0.01)
    assert brax_ant.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_bad_model_name_is_one_clear_error():
    with pytest.raises(ValueError, match="unknown model 'gym'"):
        make("ant_dir", model="gym")
    with pytest.raises(ValueError, match="unknown solver 'pgs'"):
        make("humanoid_dir", solver="pgs")


# ----------------------------------------------------------------------------- per-step agreement


SLOW_COMPILES = ("ant_dir", "humanoid_dir")  # their reference models compile for a minute or more on 2 cores


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_COMPILES else n
                                  for n in NAMES])
def test_teacher_forced_steps_match_native(name):
    # the humanoid falls slowly onto its feet (0.015 s per step): 2 calls to reach enough contact steps
    records = teacher_forced(name, 2 * B if name == "humanoid_dir" else B, seed=0)
    assert_agrees(records, name)


@pytest.mark.slow
def test_ant_contact_steps_match_native_with_elliptic_cones():
    """The ant under elliptic friction cones on both sides (at the XML's 100 / 50 solver caps; elliptic
    cones need more Newton iterations than 10): every step agrees tightly, as under the XML's pyramidal ones."""
    records = teacher_forced("ant_dir", 2 * B, seed=0, cone="elliptic", iterations=100, ls_iterations=50)
    assert sum(r["contact"] for r in records) >= 4
    assert_agrees(records, "ant_dir")


FREE_BALL_HINGE = """<mujoco><option integrator="RK4" timestep="0.01"/><worldbody>
<body pos="0 0 1"><freejoint/><geom type="box" size="0.1 0.2 0.3"/>
  <body pos="0 0 -0.3"><joint type="ball" damping="0.01"/><geom type="capsule" fromto="0 0 0 0.2 0.1 -0.4" size="0.05"/>
    <body pos="0.2 0.1 -0.4"><joint axis="1 1 0"/><geom type="capsule" fromto="0 0 0 0 0.3 0" size="0.04"/></body>
  </body></body></worldbody></mujoco>"""


def test_rk4_integrates_free_and_ball_joint_quaternions_as_mujoco():
    """A free body carrying a ball-jointed and a hinged link, spinning fast, no contacts: from each native state
    of a trajectory, one `base._rk4_step` (float32) equals native mj_step's qpos to float32's resolution, while
    MJX's own RK4 (`mjx.step`, the exponential map) is farther off than that on some step, so the check tells
    the two schemes apart."""
    from mujoco import mjx

    m = mujoco.MjModel.from_xml_string(FREE_BALL_HINGE)
    mx = mjx.put_model(m)
    d0 = mjx.make_data(mx)
    ours = jax.jit(lambda q, v: base._rk4_step(mx, d0.replace(qpos=q, qvel=v)))
    mjxs = jax.jit(lambda q, v: mjx.step(mx, d0.replace(qpos=q, qvel=v)))
    d = mujoco.MjData(m)
    d.qvel[:] = 8 * np.random.default_rng(0).normal(size=m.nv)
    worst_mjx = 0.0
    for t in range(20):
        start = jnp.asarray(d.qpos, jnp.float32), jnp.asarray(d.qvel, jnp.float32)
        mujoco.mj_step(m, d)
        assert d.ncon == 0
        step = ours(*start)
        np.testing.assert_allclose(np.asarray(step.qpos), d.qpos, rtol=0, atol=1e-6, err_msg=f"step {t}")
        np.testing.assert_allclose(np.asarray(step.qvel), d.qvel, rtol=1e-6, atol=2e-5, err_msg=f"step {t}")
        worst_mjx = max(worst_mjx, float(np.max(np.abs(np.asarray(mjxs(*start).qpos) - d.qpos))))
    assert worst_mjx > 1e-5


CAPSULE_ON_PLANE = """<mujoco><worldbody><geom type="plane" size="5 5 .1"/>
<body><freejoint/><geom type="capsule" size="0.05 0.2"/></body></worldbody></mujoco>"""


def test_plane_capsule_frames_are_mujocos():
    """A capsule resting on a plane at tilts from near-vertical (where MJX's own frame switches to a world
    axis) to horizontal: the touching end's contact has MuJoCo's distance and frame (normal and both
    tangents) under `base.mujoco_contact_frames`, and MJX's own collision table is restored after it."""
    from mujoco import mjx
    from mujoco.mjx._src import collision_driver

    m = mujoco.MjModel.from_xml_string(CAPSULE_ON_PLANE)
    mx = mjx.put_model(m)
    before = dict(collision_driver._COLLISION_FUNC)
    forward = jax.jit(lambda mx, dx: mjx.forward(mx, dx))
    with base.mujoco_contact_frames():  # traced (once) inside
        for tilt_deg in (5, 20, 29, 45, 80):
            for azimuth in (0.0, 0.7, 2.5):
                tilt = np.deg2rad(tilt_deg)
                d = mujoco.MjData(m)
                d.qpos[:3] = [0.1, -0.2, 0.05 + 0.2 * np.cos(tilt) - 0.001]  # the lower end 1 mm into the plane
                tilt_axis = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
                d.qpos[3:7] = np.r_[np.cos(tilt / 2), np.sin(tilt / 2) * tilt_axis]
                mujoco.mj_forward(m, d)
                assert d.ncon == 1
                contact = forward(mx, mjx.put_data(m, d))._impl.contact
                i = int(np.argmin(np.asarray(contact.dist)))
                np.testing.assert_allclose(float(contact.dist[i]), d.contact.dist[0], atol=1e-6)
                np.testing.assert_allclose(np.asarray(contact.frame[i]), d.contact.frame[0].reshape(3, 3),
                                           atol=1e-5, err_msg=f"tilt {tilt_deg} azimuth {azimuth}")
    assert collision_driver._COLLISION_FUNC == before


def test_control_cost_is_charged_on_the_raw_action():
    """Same next state for a and clip(a); rewards differ by exactly the cost difference."""
    name = "ant_dir"
    env, step, reset = batched(name)
    keys = jax.random.split(jax.random.PRNGKey(4), B)
    state, _ = reset(keys, jax.vmap(env.sample_task)(keys))
    a = 2.5 * jax.random.normal(keys[0], (B, env.action_dim), jnp.float32)
    clipped = jnp.clip(a, -1, 1)
    s1, _, r1, _ = step(keys[0], state, a)
    s2, _, r2, _ = step(keys[0], state, clipped)
    np.testing.assert_array_equal(np.asarray(s1.qpos), np.asarray(s2.qpos))
    gap = env.ctrl_cost_weight * (jnp.sum(a * a, -1) - jnp.sum(clipped * clipped, -1))
    assert float(gap.min()) > 1.0
    np.testing.assert_allclose(np.asarray(r2 - r1), np.asarray(gap), rtol=1e-5, atol=1e-4)


# ----------------------------------------------------------------------------- distributions


@pytest.mark.parametrize("name", [pytest.param("ant_dir", marks=pytest.mark.slow), "walker_params"])
def test_random_action_episode_lengths_match_native(name):
    ours, native = rollout_lengths(name, B, seed=0)
    assert stats.ks_2samp(ours, native).pvalue > 0.01, (np.sort(ours), np.sort(native))


def test_upside_down_ant_rests_on_its_back():
    """Started upside down, gym's ant lies on its torso and legs (z about 0.27); it must neither sink
    through the floor nor terminate, and must end where native MuJoCo ends."""
    env, step, _ = batched("ant_dir")
    m = native_model("ant_dir")
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # 180 degrees about x
    mujoco.mj_forward(m, d)
    task = env.sample_task(jax.random.PRNGKey(0))
    state = stack_states(
        [
            MjxState(
                jnp.asarray(d.qpos, jnp.float32),
                jnp.zeros(m.nv, jnp.float32),
                jnp.zeros(m.nv, jnp.float32),
                jnp.asarray(d.qpos[:2], jnp.float32),
                task,
            )
        ]
        * B
    )
    zeros = np.zeros(m.nu)
    for t in range(40):
        native_step(m, d, zeros, env.frame_skip)
        state, _, _, term = step(jax.random.PRNGKey(0), state, jnp.zeros((B, m.nu), jnp.float32))
        assert not bool(term[0]), t
    assert 0.2 < d.qpos[2] < 0.35
    assert abs(float(state.qpos[0, 2]) - d.qpos[2]) < 5e-3


# ----------------------------------------------------------------------------- longer versions


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_teacher_forced_long(name):
    for seed in (1, 2, 3):
        worst = assert_agrees(teacher_forced(name, 12 * B, seed), name)
        print(name, seed, worst)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ant_dir", "walker_params", "humanoid_dir"])
def test_random_action_episode_lengths_long(name):
    ours, native = rollout_lengths(name, 4 * B, seed=1)
    assert stats.ks_2samp(ours, native).pvalue > 0.01, (np.sort(ours), np.sort(native))


@pytest.mark.slow
def test_humanoid_newton_against_the_xmls_pgs():
    """The humanoid's solver switch (PGS 50 in the XML, which MJX lacks) measured: ours vs native PGS."""
    records = teacher_forced("humanoid_dir", 4 * B, seed=0, solver="pgs")
    worst = max(float(np.max(np.abs(r["qvel"][0] - r["qvel"][1]))) for r in records)
    rworst = max(abs(r["reward"][0] - r["reward"][1]) for r in records)
    print(f"humanoid vs native PGS: max |qvel diff| {worst:.3g}, max |reward diff| {rworst:.3g}")
    assert rworst < 0.5
