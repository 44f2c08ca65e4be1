"""The four MuJoCo task distributions (envs/mujoco/): contracts, task distributions, observations.

Per-step physics and rewards against native MuJoCo, episode-length distributions and the
upside-down ant are in tests/test_mujoco_physics.py (whose batched jitted steps these tests reuse,
so each task compiles once per test process). Here: the reset observation against native
`mj_forward` (+ `mj_rnePostConstraint`) on the same model, tolerance 1e-5 (1 + |ref|) per element
(float32 against float64 of one forward pass); task distributions; reward structure; the walker's
per-env models through the trial wrapper; the brax option's settings; checkpointing; the CPU
Cholesky lowering.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hyperjax_envs import Trial, make
from hyperjax_envs.mujoco import AntDirTask, CheetahDirTask, HumanoidDirTask, WalkerParams
from hyperjax_envs.mujoco.base import quiet_mujoco_compiler
from test_mujoco_physics import batched

OWN = importlib.resources.files("hyperjax_envs.mujoco") / "assets"
BRAX_ASSETS = importlib.resources.files("brax") / "envs" / "assets"
XML = {  # (reference, brax)
    "cheetah_dir": ("half_cheetah.xml", "half_cheetah.xml"),
    "walker_params": ("walker2d_varibad.xml", "walker2d.xml"),
    "ant_dir": ("ant.xml", "ant.xml"),
    "humanoid_dir": ("humanoid.xml", "humanoid.xml"),
}
# what brax's backend='mjx' envs use (brax/envs/{half_cheetah,walker2d,ant,humanoid}.py + the XML <option>)
BRAX = {"cheetah_dir": "halfcheetah", "walker_params": "walker2d", "ant_dir": "ant", "humanoid_dir": "humanoid"}
NAMES = list(XML)


# ----------------------------------------------------------------------------- native references


def native_model(name: str, env, task=None) -> mujoco.MjModel:
    """The native model of the env's `model` option (humanoid's PGS replaced by Newton, as MJX must)."""
    path = OWN / XML[name][0] if env.model == "reference" else BRAX_ASSETS / XML[name][1]
    with quiet_mujoco_compiler():  # (only keeps MUJOCO_LOG.TXT out of the cwd)
        m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    if name == "walker_params" and task is not None:
        for field in ("body_mass", "body_inertia", "geom_friction", "dof_damping"):
            getattr(m, field)[:] = np.asarray(getattr(task, field), np.float64)
    return m


def body(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def mass_center(m, d):
    return (m.body_mass[:, None] * d.xipos).sum(0) / m.body_mass.sum()


def with_cfrc_ext(m, d):
    """cfrc_ext of the data's last forward pass (MuJoCo 1.5 computed it inside mj_forward)."""
    d = copy.copy(d)
    mujoco.mj_rnePostConstraint(m, d)
    return d


def tracked_xy(name, m, d):
    """The quantity whose displacement the reward measures, read from data as gym does."""
    if name == "ant_dir":
        return d.xpos[body(m, "torso")][:2].copy()
    if name == "humanoid_dir":
        return mass_center(m, d)[:2]
    return np.zeros(2)  # unused by cheetah and walker: zeros


def ref_obs(name, m, d):
    if name == "cheetah_dir":  # VariBAD HalfCheetahEnv._get_obs
        return np.concatenate([d.qpos[1:], d.qvel, d.xpos[body(m, "torso")]])
    if name == "walker_params":  # gym walker: qpos[1] is the torso height (brax's XML dropped the ref)
        k = copy.copy(d)
        mujoco.mj_kinematics(m, k)
        qpos = d.qpos.copy()
        qpos[1] = k.xpos[body(m, "torso")][2]
        return np.concatenate([qpos[1:], np.clip(d.qvel, -10, 10)])
    if name == "ant_dir":
        return np.concatenate([d.qpos[2:], d.qvel])
    e = with_cfrc_ext(m, d)
    return np.concatenate([d.qpos[2:], d.qvel, d.cinert.ravel(), d.cvel.ravel(), d.qfrc_actuator, e.cfrc_ext.ravel()])


# ----------------------------------------------------------------------------- fixtures


class Jitted:
    """Single-env step/reset served by test_mujoco_physics's batched (B-env) compiled functions."""

    def __init__(self, name, **kwargs):
        self.env, self._step, self._reset = batched(name, **kwargs)
        from test_mujoco_physics import B

        self._b = B

    def _bcast(self, tree):
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (self._b, *jnp.shape(x))), tree)

    def step(self, key, state, action):
        out = self._step(key, self._bcast(state), self._bcast(action))
        return jax.tree.map(lambda x: x[0], out)

    def reset(self, key, task):
        keys = jnp.broadcast_to(key, (self._b, *key.shape))
        return jax.tree.map(lambda x: x[0], self._reset(keys, self._bcast(task)))


@pytest.fixture(scope="module")
def jitted():
    return Jitted


def task_for(name, env, seed=3):
    return env.sample_task(jax.random.PRNGKey(seed))


# ----------------------------------------------------------------------------- tests


@pytest.mark.filterwarnings("ignore:Brax System:UserWarning")
@pytest.mark.parametrize("name", NAMES)
def test_solver_settings_match_brax_mjx_env(name):
    """Our physics settings equal brax's own backend='mjx' env of the same robot (benchmark at equal physics)."""
    brax_envs = pytest.importorskip("brax.envs")
    ours = make(name, model="brax")
    with quiet_mujoco_compiler():
        b = brax_envs.get_environment(BRAX[name], backend="mjx")
    m = ours.compiled.mx
    assert int(b.sys.opt.solver) == int(m.opt.solver)
    assert int(b.sys.opt.iterations) == m.opt.iterations
    # the one deliberate difference: line-search cap 10 instead of brax's (MuJoCo's default) 50 for
    # cheetah/walker (same physics, measured against native MuJoCo when it was the default)
    assert m.opt.ls_iterations == (10 if name in ("cheetah_dir", "walker_params") else int(b.sys.opt.ls_iterations))
    assert int(b.sys.opt.disableflags) == int(m.opt.disableflags)
    assert float(b.sys.opt.timestep) == pytest.approx(float(m.opt.timestep))
    assert b._n_frames == ours.frame_skip
    assert ours.episode_length == 200 and ours.episodes_per_trial == 2


@pytest.mark.parametrize("name", NAMES)
def test_reset_matches_native_forward(name, jitted):
    """Reset observation and tracked position equal native mj_forward (+ rnePostConstraint) at the reset state."""
    J = jitted(name)
    env = J.env
    for seed in range(3):
        task = task_for(name, env, seed)
        state, obs = J.reset(jax.random.PRNGKey(seed), task)
        m = native_model(name, env, task)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = np.asarray(state.qpos), np.asarray(state.qvel)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(np.asarray(obs), ref_obs(name, m, d), rtol=1e-5, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(np.asarray(state.track), tracked_xy(name, m, d), atol=1e-6)
        assert obs.dtype == jnp.float32 and state.qpos.dtype == jnp.float32
        assert jax.tree.all(jax.tree.map(lambda x: x.dtype != jnp.float64, state))
        # reset noise as gym: |qpos - qpos0| <= scale
        assert np.abs(np.asarray(state.qpos) - m.qpos0).max() <= env.reset_noise_scale + 1e-6


def test_cheetah_direction_flips_velocity_term(jitted):
    J = jitted("cheetah_dir")
    state, _ = J.reset(jax.random.PRNGKey(1), CheetahDirTask(jnp.float32(1.0)))
    a = jnp.linspace(-0.8, 0.9, 6, dtype=jnp.float32)
    for _ in range(3):  # get moving
        state, *_ = J.step(jax.random.PRNGKey(0), state, a)
    fwd = J.step(jax.random.PRNGKey(0), state._replace(task=CheetahDirTask(jnp.float32(1.0))), a)
    bwd = J.step(jax.random.PRNGKey(0), state._replace(task=CheetahDirTask(jnp.float32(-1.0))), a)
    np.testing.assert_array_equal(np.asarray(fwd[0].qpos), np.asarray(bwd[0].qpos))  # task does not touch physics
    velocity = float(fwd[0].qpos[0] - state.qpos[0]) / J.env.dt
    ctrl = 0.05 * float(jnp.sum(a * a))
    assert abs(velocity) > 0.05
    np.testing.assert_allclose(float(fwd[2]), velocity - ctrl, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(float(bwd[2]), -velocity - ctrl, rtol=1e-4, atol=1e-5)
    tasks = jax.vmap(J.env.sample_task)(jax.random.split(jax.random.PRNGKey(0), 64)).direction
    assert set(np.unique(np.asarray(tasks)).tolist()) == {-1.0, 1.0}


@pytest.mark.parametrize("name", ["ant_dir", pytest.param("humanoid_dir", marks=pytest.mark.slow)])  # its compile
def test_direction_reward_follows_angle(name, jitted):
    J = jitted(name)
    env = J.env
    Task = AntDirTask if name == "ant_dir" else HumanoidDirTask
    state, _ = J.reset(jax.random.PRNGKey(2), Task(jnp.float32(0.0)))
    a = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, env.action_dim), jnp.float32)
    for _ in range(2):
        state, *_ = J.step(jax.random.PRNGKey(0), state, a)
    state = state._replace(qvel=state.qvel.at[:2].set(jnp.array([0.6, -0.4])))  # move the root sideways
    out = {
        th: J.step(jax.random.PRNGKey(0), state._replace(task=Task(jnp.float32(th))), a) for th in (0.0, 1.0, -1.0, 2.5)
    }
    disp = np.asarray(out[0.0][0].track - state.track, np.float64)
    scale = 1 / env.dt if name == "ant_dir" else 0.25 / env.compiled.timestep
    base_r = float(out[0.0][2]) - scale * disp[0]  # everything but the direction term
    for th, (new, _, r, _) in out.items():
        np.testing.assert_array_equal(np.asarray(new.qpos), np.asarray(out[0.0][0].qpos))
        expected = base_r + scale * disp @ np.array([np.cos(th), np.sin(th)])
        np.testing.assert_allclose(float(r), expected, rtol=1e-4, atol=1e-3)
    assert np.linalg.norm(disp) * scale > 0.2
    angles = np.asarray(jax.vmap(env.sample_task)(jax.random.split(jax.random.PRNGKey(0), 256)).angle)
    if name == "ant_dir":  # the reference's angle in {-1, +1} radians
        assert set(np.unique(angles).tolist()) == {-1.0, 1.0}
    else:
        assert angles.min() >= 0 and angles.max() < 2 * np.pi
        assert np.histogram(angles, bins=4, range=(0, 2 * np.pi))[0].min() > 40


# Walker: random physical parameters in a vmapped batch, through the trial wrapper

EP_LEN = 4


@pytest.fixture(scope="module")
def walker_rollout():
    """B=3 walkers, episodes of EP_LEN steps, 2 per trial, 3 trials (+2 steps), random actions."""
    env = WalkerParams(episode_length=EP_LEN)
    trial = Trial(env)
    B, T = 3, 3 * 2 * EP_LEN + 2

    @jax.jit
    def rollout(key):
        k0, k1 = jax.random.split(key)
        s, obs0 = jax.vmap(trial.reset)(jax.random.split(k0, B))

        def body(s, k):
            a = 0.3 * jax.random.uniform(k, (B, env.action_dim), minval=-1, maxval=1)
            s2, ts = jax.vmap(trial.step)(s, a)
            return s2, (s.task, s.env_state.task, ts)

        return obs0, jax.lax.scan(body, s, jax.random.split(k1, T))

    obs0, (last, (task_before, env_task_before, ts)) = rollout(jax.random.PRNGKey(0))
    return env, trial, obs0, task_before, env_task_before, ts


def test_walker_params_differ_across_batch_and_respect_bounds(walker_rollout):
    env, trial, obs0, tasks, _, _ = walker_rollout
    default = env.default_task()
    spec = {"body_mass": 1.5, "body_inertia": 1.5, "geom_friction": 1.5, "dof_damping": 1.3}
    for field, b in spec.items():
        x = np.asarray(getattr(tasks, field))[0]  # (B, ...) at t=0
        d0 = np.asarray(getattr(default, field))
        nz = d0 != 0
        ratio = x[:, nz] / d0[nz]
        assert (ratio >= b**-3 * (1 - 1e-5)).all() and (ratio <= b**3 * (1 + 1e-5)).all(), field
        u = np.log(ratio) / np.log(b)
        assert u.min() < -1.5 and u.max() > 1.5, field  # spread over the log-uniform range
        assert not np.allclose(x[0], x[1]) and not np.allclose(x[1], x[2]), field  # per-env draws
        assert (x[:, ~nz] == 0).all()  # world body mass/inertia and dof 0-2 damping stay 0
    assert obs0.shape == (3, env.obs_dim + 1)


def test_walker_params_fixed_within_trial_and_resampled_across(walker_rollout):
    env, trial, _, tasks, env_tasks, ts = walker_rollout
    done = np.asarray(ts.done)  # (T, B)
    ep_done = np.asarray(ts.episode_done)
    mass = np.asarray(tasks.body_mass)  # (T, B, nbody): the task in force at each step
    np.testing.assert_array_equal(mass, np.asarray(env_tasks.body_mass))  # env state carries the same task
    T, B = done.shape
    for b in range(B):
        assert done[:, b].sum() >= 2
        for t in range(1, T):
            same = np.array_equal(mass[t, b], mass[t - 1, b])
            assert same == (not done[t - 1, b]), (t, b)  # changes exactly after a trial boundary
    # trial boundaries only at the end of the 2nd episode; the done flag is appended to the obs
    for b in range(B):
        ends = np.flatnonzero(ep_done[:, b])
        assert done[ends, b].tolist() == [i % 2 == 1 for i in range(len(ends))]
    flag = np.asarray(ts.obs)[..., -1]
    np.testing.assert_array_equal(flag, (ep_done & ~done).astype(np.float32))
    np.testing.assert_array_equal(np.asarray(ts.next_obs)[..., -1], ep_done.astype(np.float32))


def test_walker_params_change_the_dynamics(jitted):
    J = jitted("walker_params")
    env = J.env
    t1, t2 = env.sample_task(jax.random.PRNGKey(10)), env.sample_task(jax.random.PRNGKey(11))
    state, _ = J.reset(jax.random.PRNGKey(0), t1)
    a = jnp.full(6, 0.5, jnp.float32)
    s1 = J.step(jax.random.PRNGKey(0), state, a)[0]
    s2 = J.step(jax.random.PRNGKey(0), state._replace(task=t2), a)[0]
    assert np.abs(np.asarray(s1.qvel - s2.qvel)).max() > 1e-3
    # the model a step uses is the shared one with exactly the task's arrays
    model = env.task_model(t2)
    for field in ("body_mass", "body_inertia", "geom_friction", "dof_damping"):
        np.testing.assert_array_equal(np.asarray(getattr(model, field)), np.asarray(getattr(t2, field)))


@pytest.mark.parametrize(
    "height,angle,terminated",
    # leaning by -0.95 rad lets the torso go below 0.8 m with no foot on the floor (no contact forces)
    [
        (1.25, 0.0, False),
        (0.78, -0.95, True),
        (0.82, -0.95, False),
        (2.1, 0.0, True),
        (1.9, 0.0, False),
        (1.25, 1.2, True),
        (1.25, -1.2, True),
        (1.25, 0.9, False),
    ],
)
def test_walker_termination_rule(jitted, height, angle, terminated):
    """Terminates unless 0.8 < height < 2.0 and |angle| < 1 (SPEC), height = torso z."""
    J = jitted("walker_params")
    env = J.env
    state, _ = J.reset(jax.random.PRNGKey(0), env.default_task())
    qpos = np.asarray(env.compiled.qpos0).copy()
    qpos[1] = height - env.height_offset
    qpos[2] = angle
    state = state._replace(qpos=jnp.asarray(qpos), qvel=jnp.zeros_like(state.qvel))
    _, obs, _, term = J.step(jax.random.PRNGKey(0), state, jnp.zeros(6, jnp.float32))
    assert bool(term) == terminated
    assert abs(float(obs[0]) - height) < 0.01  # obs[0] is the torso height, as in gym


def test_registry_and_static_fields():
    for name in NAMES:
        env = make(name)
        assert not env.discrete and env.episode_length == 200 and env.episodes_per_trial == 2
        assert hash(env) == hash(make(name))  # hashable, static: closes over jit
        assert dataclasses.is_dataclass(env)
    assert (
        make("cheetah_dir").obs_dim,
        make("walker_params").obs_dim,
        make("ant_dir").obs_dim,
        make("humanoid_dir").obs_dim,
    ) == (20, 17, 27, 376)
    assert [make(n).action_dim for n in NAMES] == [6, 6, 8, 17]


def test_env_state_survives_a_checkpoint(jitted, tmp_path):
    """Every task's state goes through orbax (the trainer checkpoints the env state with the rest)."""
    from hyperjax.checkpoint import Checkpointer

    for name in NAMES:
        J = jitted(name)
        state, _ = J.reset(jax.random.PRNGKey(0), task_for(name, J.env))
        ck = Checkpointer(tmp_path / name)
        ck.save(0, state)
        ck.close()
        ck = Checkpointer(tmp_path / name)  # read back as a resumed run does
        back = ck.restore(state, 0)
        ck.close()
        assert jax.tree.structure(back) == jax.tree.structure(state)
        for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(back), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_cpu_cholesky_is_scoped_to_the_envs_physics():
    """Inside the envs' physics, MJX's factorisations lower to XLA's own Cholesky on the CPU (not
    jaxlib's LAPACK call, whose batch fan-out can deadlock the thread pool: envs/mujoco/base.py) and
    give the same factors; a plain `jnp.linalg.cholesky` compiled after importing the envs keeps
    jaxlib's LAPACK lowering."""
    from hyperjax_envs.mujoco import base

    rng = np.random.default_rng(0)
    a = rng.normal(size=(64, 9, 9)).astype(np.float32)
    spd = a @ np.swapaxes(a, -1, -2) + 9 * np.eye(9, dtype=np.float32)
    env = make("cheetah_dir")  # (module imported: the scoped rule is installed)
    plain = jax.jit(jnp.linalg.cholesky).lower(spd).as_text()
    assert "lapack_spotrf" in plain and "stablehlo.cholesky" not in plain

    def scoped(x):
        with base.physics_scope():
            return jnp.linalg.cholesky(x)

    hlo = jax.jit(scoped).lower(spd).as_text()
    assert "stablehlo.cholesky" in hlo and "lapack_spotrf" not in hlo
    np.testing.assert_allclose(
        np.asarray(jax.jit(scoped)(spd)), np.linalg.cholesky(spd.astype(np.float64)), rtol=1e-5, atol=1e-5
    )
    key = jax.random.PRNGKey(0)
    state, _ = env.reset(key, env.sample_task(key))
    step_hlo = jax.jit(env.step).lower(key, state, jnp.zeros(env.action_dim)).as_text()
    assert "stablehlo.cholesky" in step_hlo and "lapack_spotrf" not in step_hlo  # (its triangular solves stay LAPACK)


@pytest.mark.slow  # a minute of compile and 1024 envs on 2 cores
def test_vmapped_cheetah_step_at_1024_envs_finishes_on_cpu():
    """The hang itself: with jaxlib 0.10's LAPACK Cholesky, 5 vmapped cheetah env steps (25 `mjx.step`s) at
    1024 envs never returned on a 2-core machine (two factorisations blocking both pool threads). A
    subprocess, so a regression fails here instead of hanging the suite."""
    import subprocess
    import sys

    script = (
        "import jax, jax.numpy as jnp\n"
        "from hyperjax_envs import make\n"
        "env, keys = make('cheetah_dir'), jax.random.split(jax.random.key(0), 1024)\n"
        "state, _ = jax.vmap(env.reset)(keys, jax.vmap(env.sample_task)(keys))\n"
        "def step(s, a):\n"
        "    s, _, r, _ = jax.vmap(env.step)(keys, s, a)\n"
        "    return s, r\n"
        "actions = jax.random.uniform(keys[0], (5, 1024, env.action_dim), minval=-1, maxval=1)\n"
        "_, rewards = jax.jit(lambda s, a: jax.lax.scan(step, s, a))(state, actions)\n"
        "print(bool(jnp.isfinite(rewards).all()))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("True")
