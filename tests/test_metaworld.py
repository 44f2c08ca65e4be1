"""ML1 Pick-Place: the task variations, the native Meta-World shim, and the MJX port against native Meta-World.

Tests that need native Meta-World (`make metaworld`) skip without it; the MJX env needs its scene too.
"""

import numpy as np
import pytest
from hyperjax_envs.metaworld import native, tasks

needs_metaworld = pytest.mark.skipif(
    not native.available(), reason="native Meta-World is not installed (make metaworld)"
)


def scripted_action(obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Meta-World's SawyerPickPlaceV3Policy, fed the goal that ML1 hides from the observation."""
    from metaworld.policies import SawyerPickPlaceV3Policy

    o = np.array(obs, np.float64)
    o[-3:] = goal
    return SawyerPickPlaceV3Policy().get_action(o)


# --- task variations (no metaworld needed) ---


def test_task_variations_follow_metaworlds_rule():
    for split in ("train", "test"):
        v = tasks.ml1_rand_vecs(0, split)
        assert v.shape == (50, 6)
        assert np.all(v >= tasks.PICK_PLACE_LOW) and np.all(v <= tasks.PICK_PLACE_HIGH)
        assert np.all(np.linalg.norm(v[:, :2] - v[:, 3:5], axis=1) >= tasks.MIN_XY_DISTANCE)
        assert len(np.unique(v, axis=0)) == 50
    # train and test are disjoint draws (seed and seed + 1)
    assert not np.any(np.all(tasks.ml1_rand_vecs(0, "train")[:, None] == tasks.ml1_rand_vecs(0, "test")[None], -1))


def test_an_inflated_box_contacts_where_a_margin_would():
    """`scene.inflate_box(m, g, margin)` stands in for a contact margin MJX cannot use: a box resting 0.4 mm above
    a floor box collides as the same box with a 1 mm margin does (MuJoCo's `pos = dist - margin`), and its
    mass stays."""
    import mujoco
    from hyperjax_envs.metaworld import scene

    xml = """<mujoco><worldbody><geom name="floor" type="box" size="1 1 0.1" pos="0 0 -0.1"/>
             <body pos="0 0 0.0204"><freejoint/><geom name="finger" type="box" size="0.02 0.02 0.02" {}/></body>
             </worldbody></mujoco>"""

    def contacts(m):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        return sorted(float(c.dist - c.includemargin) for c in d.contact[: d.ncon])

    with_margin = mujoco.MjModel.from_xml_string(xml.format('margin="0.001"'))
    inflated = mujoco.MjModel.from_xml_string(xml.format(""))
    assert contacts(inflated) == []  # 0.4 mm apart: no contact without a margin
    mass = inflated.body_mass.copy()
    scene.inflate_box(inflated, inflated.geom("finger").id, 0.001)
    a, b = contacts(with_margin), contacts(inflated)
    assert len(a) == len(b) == 4
    np.testing.assert_allclose(b, a, atol=1e-9)
    np.testing.assert_allclose(a, -0.0006, atol=1e-9)
    np.testing.assert_array_equal(inflated.body_mass, mass)


@needs_metaworld
@pytest.mark.parametrize("seed", [0, 11])
def test_task_variations_equal_metaworld_ml1(seed):
    for split in ("train", "test"):
        _, mw_tasks = native.make_ml1(split, seed=seed)
        np.testing.assert_array_equal(tasks.ml1_rand_vecs(seed, split), native.task_rand_vecs(mw_tasks))


def test_quat_from_matrix_matches_scipy():
    import jax
    from hyperjax_envs.metaworld.sawyer import quat_from_matrix
    from scipy.spatial.transform import Rotation

    rots = Rotation.random(200, random_state=0)
    # near-identity and near-180-degree rotations exercise every branch of the decision
    extra = Rotation.from_rotvec(np.array([[1e-4, 0, 0], [np.pi - 1e-3, 0, 0], [0, np.pi, 0], [0, 0, 3.1]]))
    mats = np.concatenate([rots.as_matrix(), extra.as_matrix()])
    ours = np.asarray(jax.vmap(quat_from_matrix)(mats.astype(np.float32)))
    np.testing.assert_allclose(ours, Rotation.from_matrix(mats).as_quat(), atol=2e-6)


# --- native Meta-World under the shim ---


@needs_metaworld
def test_native_scripted_policy_succeeds_and_shim_contacts_match_loop():
    env, mw_tasks = native.make_ml1("train", seed=0)
    goals = native.task_rand_vecs(mw_tasks)[:, 3:]
    touching_seen = 0
    for i in (0, 1):
        env.set_task(mw_tasks[i])
        obs, _ = env.reset()
        success = False
        for _ in range(500):
            obs, _, _, _, info = env.step(scripted_action(obs, goals[i]))
            success |= info["success"] > 0
            oid = env.data.geom("objGeom").id
            shim = env.touching_object(oid)
            assert shim == native.original_touching_object(env, oid)
            touching_seen += shim
        assert success, f"scripted policy failed on train task {i}"
    assert touching_seen > 50  # the comparison covered grasping steps, not only empty contact sets


@needs_metaworld
def test_hand_reset_reproduces_native_reset():
    from hyperjax_envs.metaworld import scene

    env, mw_tasks = native.make_ml1("train", seed=0)
    env.set_task(mw_tasks[3])
    env.reset()
    d = scene.hand_reset(scene.native_model())
    np.testing.assert_array_equal(d.qpos[:9], env.data.qpos[:9])  # arm and gripper: bit-identical
    np.testing.assert_array_equal(d.qpos[12:], env.data.qpos[12:])  # puck orientation at rest
    np.testing.assert_array_equal(d.mocap_pos, env.data.mocap_pos)


# --- MJX port against native Meta-World ---


@pytest.fixture(scope="module")
def mjx_env():
    if not native.available():
        pytest.skip("native Meta-World is not installed (make metaworld): the MJX scene comes from it")
    from hyperjax_envs.metaworld.pick_place import ML1PickPlace

    return ML1PickPlace()


@pytest.mark.slow  # building the MJX model and compiling its kinematics: over a minute on 2 shared cores
def test_mjx_reset_matches_native(mjx_env):
    import jax

    env, mw_tasks = native.make_ml1("test", seed=0)
    ours = type(mjx_env)(split="test")
    idx = np.arange(5)
    _, obs = jax.jit(jax.vmap(ours.reset))(jax.random.split(jax.random.key(0), 5), jax.vmap(ours.task)(idx))
    for k, i in enumerate(idx):
        env.set_task(mw_tasks[i])
        nobs, _ = env.reset()
        # hand and gripper to float32 precision; the puck's resting tilt differs by ~1e-4 (prism vs cylinder)
        np.testing.assert_allclose(np.asarray(obs[k]), nobs, atol=5e-4)
        np.testing.assert_allclose(np.asarray(obs[k])[:4], nobs[:4], atol=2e-5)
    assert np.all(np.asarray(obs)[:, -3:] == 0)  # goal hidden (ML1)


# per-step tolerances (absolute) by observation part; measured maxima over these 60 steps: scripted
# (grasp, lift, success from step ~52) hand 8.0e-4, gripper opening 1.5e-2, puck position 1.2e-3,
# puck quaternion 3.0e-2 (the prism puck sits differently in the closed gripper than the cylinder),
# reward 9.6 of max |r| 1222; random actions 2.3e-4, 1.2e-6, 1.4e-4, 4.7e-4, reward 1.9e-4
OBS_TOLERANCE = {"hand": (slice(0, 3), 2e-3), "gripper": (slice(3, 4), 3e-2), "puck": (slice(4, 7), 3e-3),
                 "puck_quat": (slice(7, 11), 6e-2)}


@pytest.mark.slow  # ~10 min on the shared 2-core CPU (compile 2-3 min, then 60 steps of 2 envs)
def test_mjx_steps_match_native_under_scripted_and_random_actions(mjx_env):
    """The same action sequences from the same initial state, native vs MJX: the native scripted
    policy's actions on train task 0 (a grasp, lift and place that succeeds at step ~52) and uniform
    random actions on train task 2, replayed open loop through MJX. Per step: observation parts within
    `OBS_TOLERANCE` (this and the previous frame), reward within 2% of the episode's largest |reward|,
    success identical but where native's puck lies within the puck's tolerance of the success distance (0.07
    from the goal), which a trajectory inside the tolerances may cross a step apart (task 0: 0.07014 at step 51),
    and each episode's outcome identical."""
    import jax
    import jax.numpy as jnp

    steps = 60
    env, mw_tasks = native.make_ml1("train", seed=0)
    goals = native.task_rand_vecs(mw_tasks)[:, 3:]
    rng = np.random.default_rng(0)
    cases = [(0, "scripted"), (2, "random")]
    actions, n_obs, n_rew, n_succ, n_dist = [], [], [], [], []
    for i, kind in cases:
        env.set_task(mw_tasks[i])
        obs, _ = env.reset()
        acts, os_, rs, ss, ds = [], [], [], [], []
        for _ in range(steps):
            a = scripted_action(obs, goals[i]) if kind == "scripted" else rng.uniform(-1, 1, 4)
            obs, r, _, _, info = env.step(a)
            acts.append(a), os_.append(obs), rs.append(r), ss.append(info["success"] > 0)
            ds.append(np.linalg.norm(obs[4:7] - goals[i]))
        actions.append(acts), n_obs.append(os_), n_rew.append(rs), n_succ.append(ss), n_dist.append(ds)
    actions = jnp.asarray(np.array(actions, np.float32)).swapaxes(0, 1)  # (T, B, 4)
    idx = jnp.array([c[0] for c in cases])

    @jax.jit
    def rollout(actions):
        keys = jax.random.split(jax.random.key(0), len(cases))
        state, _ = jax.vmap(mjx_env.reset)(keys, jax.vmap(mjx_env.task)(idx))

        def body(s, a):
            s, o, r, _ = jax.vmap(mjx_env.step)(keys, s, a)
            return s, (o, r, jax.vmap(mjx_env.success)(s))

        return jax.lax.scan(body, state, actions)[1]

    obs, rew, succ = (np.asarray(x).swapaxes(0, 1) for x in rollout(actions))
    n_obs, n_rew = np.array(n_obs), np.array(n_rew)
    for name, (part, tol) in OBS_TOLERANCE.items():
        for frame in (0, 18):
            sl = slice(part.start + frame, part.stop + frame)
            np.testing.assert_allclose(obs[..., sl], n_obs[..., sl], atol=tol, err_msg=name)
    np.testing.assert_array_equal(obs[..., 11:18], 0)
    for c in range(len(cases)):
        np.testing.assert_allclose(rew[c], n_rew[c], atol=0.02 * np.abs(n_rew[c]).max(), err_msg=cases[c][1])
    n_succ = np.array(n_succ)
    near = np.abs(np.array(n_dist) - 0.07) < np.sqrt(3) * OBS_TOLERANCE["puck"][1]
    np.testing.assert_array_equal(np.where(near, False, succ), np.where(near, False, n_succ))
    np.testing.assert_array_equal(succ.any(axis=1), n_succ.any(axis=1))
    assert n_succ[0].any()  # the scripted case reached success inside the compared steps


@needs_metaworld
def test_jax_scripted_policy_equals_metaworlds():
    import jax
    from hyperjax_envs.metaworld.scripted import pick_place_action

    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.3, 0.3, (300, 39)) + np.r_[0, 0.6, 0.1, 0.5, 0, 0.65, 0.02, np.zeros(32)]
    obs[:, 3] = rng.uniform(0.6, 0.9, 300)
    obs[::3, 4:7] = obs[::3, :3] + rng.uniform(-0.03, 0.03, (100, 3))  # near the puck: every branch
    goals = rng.uniform(-0.1, 0.3, (300, 3)) + np.r_[0, 0.8, 0]
    ours = np.asarray(jax.vmap(pick_place_action)(obs.astype(np.float32), goals.astype(np.float32)))
    theirs = np.stack([scripted_action(o, g) for o, g in zip(obs, goals, strict=True)])
    np.testing.assert_allclose(ours, theirs, atol=1e-4)


# --- the v2 reward ---


def test_v2_shaping_functions_match_their_formulas():
    """Meta-World's long-tail tolerance (0.1 at one margin's distance) and Hamacher product, by hand."""
    from hyperjax_envs.metaworld import shaping

    x = np.array([-0.3, 0.0, 0.02, 0.05, 0.15, 0.25])
    got = np.asarray(shaping.tolerance(x, 0.0, 0.05, 0.1))
    d = np.where(x < 0, -x, x - 0.05) / 0.1
    want = np.where((x >= 0) & (x <= 0.05), 1.0, 1 / (d**2 * 9 + 1))
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert abs(float(shaping.tolerance(0.15, 0.0, 0.05, 0.1)) - 0.1) < 1e-6  # one margin out: value_at_margin
    np.testing.assert_array_equal(np.asarray(shaping.tolerance(x, 0.0, 0.05, 0.0)), (x >= 0) & (x <= 0.05))
    a, b = np.array([0.0, 1.0, 0.5, 0.3]), np.array([0.0, 0.7, 0.5, 0.9])
    np.testing.assert_allclose(np.asarray(shaping.hamacher(a, b)),
                               [0.0, 0.7, 0.25 / 0.75, 0.27 / (1.2 - 0.27)], rtol=1e-6)


@needs_metaworld
def test_v2_reward_equals_native_metaworld_on_its_states():
    """`reward_v2` on native Meta-World's own states (scripted: reach, grasp, lift, place, success; then
    random actions) against its `reward_function_version="v2"` reward, every step."""
    import jax
    from hyperjax_envs.metaworld.families.objects import reward_v2

    f = jax.jit(reward_v2)
    env, mw_tasks = native.make_ml1("train", seed=0, reward_function_version="v2")
    vecs = native.task_rand_vecs(mw_tasks)
    rng = np.random.default_rng(1)
    got, want, solved = [], [], False
    for i, kind, steps in ((0, "scripted", 150), (3, "scripted", 150), (5, "random", 100)):
        env.set_task(mw_tasks[i])
        obs, _ = env.reset()
        for _ in range(steps):
            a = scripted_action(obs, vecs[i, 3:]) if kind == "scripted" else rng.uniform(-1, 1, 4)
            obs, r, _, _, info = env.step(a)
            pads = np.stack([env.get_body_com("leftpad"), env.get_body_com("rightpad")])
            ours, to_goal = f(np.float32(obs), np.float32(env.tcp_center), np.float32(pads), np.float32(a),
                              np.float32(vecs[i, :3]), np.float32(vecs[i, 3:]), np.float32(env.init_tcp))
            got.append(float(ours)), want.append(r)
            assert (float(to_goal) <= 0.07) == (info["success"] > 0)
            solved |= info["success"] > 0
    np.testing.assert_allclose(got, want, atol=1e-4)  # float32 against float64, rewards in [0, 10]
    assert solved and max(want) == 10.0 and min(want) < 1.0  # the whole range of the reward was visited
