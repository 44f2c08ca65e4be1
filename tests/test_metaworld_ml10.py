"""ML10's task classes (`envs/metaworld/families/`) against native Meta-World, on native Meta-World's own
states: task vectors, observed objects, reset constants, v2 rewards and success under scripted and random
actions. All need native Meta-World (`make metaworld`) and skip without it; the MJX envs' physics against
native is `test_metaworld_ml10_mjx.py`'s.
"""

import functools

import numpy as np
import pytest
from hyperjax_envs.metaworld import native, tasks
from hyperjax_envs.metaworld.families import FAMILIES

pytestmark = pytest.mark.skipif(not native.available(), reason="native Meta-World is not installed (make metaworld)")

SEED = 0
CLASSES = [(n, "train") for n in tasks.ML10_TRAIN] + [(n, "test") for n in tasks.ML10_TEST]
IMPLEMENTED = [c for c in CLASSES if c[0] in FAMILIES]


@functools.cache
def ml10(seed: int = SEED):
    import metaworld

    native.apply_compat()
    return metaworld.ML10(seed=seed)


def native_env(name: str, split: str, index: int):
    """The native env of class `name` set to its `index`-th task of ML10(SEED)'s `split`, reset."""
    bench = ml10()
    classes = bench.train_classes if split == "train" else bench.test_classes
    class_tasks = [t for t in (bench.train_tasks if split == "train" else bench.test_tasks) if t.env_name == name]
    env = classes[name]()
    env.set_task(class_tasks[index])
    obs, _ = env.reset()
    return env, obs, native.task_rand_vecs(class_tasks)


def scripted_policy(name: str):
    import metaworld.policies as policies

    title = "".join(part.capitalize() for part in name.removesuffix("-v3").replace("insert", "insertion").split("-"))
    return getattr(policies, f"Sawyer{title}V3Policy")()


def test_ml10_task_vectors_equal_metaworlds():
    if len(IMPLEMENTED) < len(CLASSES):
        pytest.skip("not every ML10 class is implemented yet")
    bench = ml10()
    for split, mw_tasks in (("train", bench.train_tasks), ("test", bench.test_tasks)):
        ours = tasks.ml10_rand_vecs(SEED, split)
        for name, vecs in ours.items():
            native_vecs = native.task_rand_vecs([t for t in mw_tasks if t.env_name == name])
            np.testing.assert_array_equal(vecs, native_vecs, err_msg=name)


@pytest.mark.parametrize("name,split", IMPLEMENTED)
def test_family_draws_as_native_reset(name, split):
    """From one generator state, two `Family.draw`s give the vector a native `reset()` leaves (its two
    `reset_model` calls), and leave the generator where native leaves it."""
    env, _, _ = native_env(name, split, 0)
    env._freeze_rand_vec = False
    for seed in (1, 2, 3):
        np.random.seed(seed)
        env.reset()
        rng = np.random.RandomState(seed)
        FAMILIES[name].draw(rng)
        np.testing.assert_array_equal(FAMILIES[name].draw(rng), env._last_rand_vec)
        assert rng.uniform() == np.random.uniform()


@pytest.mark.parametrize("name,split", IMPLEMENTED)
def test_family_matches_native_on_native_states(name, split):
    """Per class, on 3 tasks: the observed objects, the reset constants' targets, and each step's reward and
    success under the scripted policy (fed the hidden goal) then random actions, computed by the family on
    native Meta-World's data, equal native Meta-World's. The family computes in float64 here (the MJX envs
    run it in float32), so that the formulas are checked to 1e-6."""
    import jax
    family = FAMILIES[name]
    rng = np.random.default_rng(0)
    successes = 0
    with jax.enable_x64(True):
        for index in (0, 17, 33):
            successes += _run_task(family, name, split, index, rng)
    assert successes >= 1, "the scripted policy never succeeded: the comparison never reached the success branch"


def _run_task(family, name, split, index, rng) -> bool:
    """One task: the checks of the test above; True when the scripted policy solved it."""
    from hyperjax_envs.metaworld.sawyer import Ids

    env, obs, vecs = native_env(name, split, index)
    ids = Ids.of(env.model)
    np.testing.assert_allclose(np.asarray(family.objects(env.data, ids)), obs[4:18], atol=1e-6)
    # copied: indexing native data gives views that the next step would overwrite
    k = {key: np.array(v) for key, v in family.constants(env.data, vecs[index], ids, env.init_tcp).items()}
    if "target" in k:
        np.testing.assert_allclose(np.asarray(k["target"]), env._target_pos, atol=1e-6)
    if "obj_init" in k:
        np.testing.assert_allclose(np.asarray(k["obj_init"]), env.obj_init_pos, atol=1e-6)
    policy = scripted_policy(name)
    solved = False
    for t in range(160):
        if t < 120:
            seen = np.array(obs)
            seen[-3:] = env._target_pos
            action = np.clip(policy.get_action(seen), -1, 1)
        else:
            action = rng.uniform(-1, 1, 4)
        obs, reward, _, _, info = env.step(action)
        ours, success = family.reward(env.data, obs, action, k, ids, env.init_tcp)
        np.testing.assert_allclose(float(ours), reward, rtol=1e-6, atol=1e-6, err_msg=f"task {index} step {t}")
        assert bool(success) == bool(info["success"]), f"task {index} step {t}"
        solved |= bool(info["success"])
    return solved


@pytest.mark.parametrize("xml", sorted({f.scene for f in FAMILIES.values()}))
def test_scene_prisms_fill_their_cylinders(xml):
    """Each colliding cylinder of the native scene becomes a prism inscribed in it (`scene.mjx_scene`), in the
    cylinder's own frame wherever the MJCF placed it (`euler`, `axisangle`, `fromto`): every vertex within the
    cylinder, reaching its radius and both end caps."""
    import mujoco
    from hyperjax_envs.metaworld import scene

    ref, ours = scene.native_model(f"sawyer_xyz/{xml}"), scene.mjx_scene(xml)
    d_ref, d_ours = mujoco.MjData(ref), mujoco.MjData(ours)
    mujoco.mj_forward(ref, d_ref), mujoco.mj_forward(ours, d_ours)
    cylinders = [i for i in range(ref.ngeom) if ref.geom_type[i] == mujoco.mjtGeom.mjGEOM_CYLINDER
                 and (ref.geom_contype[i] or ref.geom_conaffinity[i])]
    prisms = [i for i in range(ours.ngeom) if "_prism" in ours.geom(i).name]
    assert len(prisms) == len(cylinders)
    for c, p in zip(cylinders, prisms, strict=True):
        mesh = ours.geom_dataid[p]
        verts = ours.mesh_vert[ours.mesh_vertadr[mesh]:ours.mesh_vertadr[mesh] + ours.mesh_vertnum[mesh]]
        world = d_ours.geom_xpos[p] + verts @ d_ours.geom_xmat[p].reshape(3, 3).T
        local = (world - d_ref.geom_xpos[c]) @ d_ref.geom_xmat[c].reshape(3, 3)  # in the cylinder's frame
        radius, half = ref.geom_size[c][:2]
        np.testing.assert_allclose(np.abs(local[:, 2]), half, atol=1e-6, err_msg=ours.geom(p).name)
        np.testing.assert_allclose(np.linalg.norm(local[:, :2], axis=1), radius, atol=1e-6, err_msg=ours.geom(p).name)
        assert ours.geom_contype[p] == ref.geom_contype[c] and ours.geom_conaffinity[p] == ref.geom_conaffinity[c]


def native_contacts(name: str, split: str, index: int, stream: str, rng: np.random.Generator,
                    noise: float = 0.0, steps: int = 500) -> set:
    """The body pairs (`scene.body_pair`) in contact at any step of one native episode of class `name` on its
    `index`-th task, under `stream`: "scripted" (the class's scripted policy), "noisy" (the same plus Gaussian
    noise of s.d. `noise`) or "random" (uniform actions); actions clipped to [-1, 1]."""
    from hyperjax_envs.metaworld import scene

    env, obs, _ = native_env(name, split, index)
    policy = scripted_policy(name)
    m, d = env.model, env.data
    pairs = set()
    for _ in range(steps):
        if stream == "random":
            a = rng.uniform(-1, 1, 4)
        else:
            seen = np.array(obs)
            seen[-3:] = env._target_pos
            a = policy.get_action(seen)
            if stream == "noisy":
                a = a + rng.normal(0.0, noise, 4)
        obs, *_ = env.step(np.clip(a, -1, 1))
        pairs |= {scene.body_pair(m, m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]) for c in d.contact[: d.ncon]}
    return pairs


def _body_pairs(m) -> set:
    """The body pairs (`scene.body_pair`) among MJX's candidate geom pairs of `m` (its collision driver's list)."""
    from hyperjax_envs.metaworld import scene
    from mujoco.mjx._src import collision_driver

    return {scene.body_pair(m, m.geom_bodyid[g1], m.geom_bodyid[g2]) for g1, g2, _ in collision_driver.geom_pairs(m)}


@pytest.mark.parametrize("name,split", [c for c in IMPLEMENTED if c[0] != "pick-place-v3"])
def test_mjx_scene_collides_what_touches_natively(name, split):
    """A class's MJX scene drops from collision detection exactly the body pairs that neither touched in the
    native census (`contacts.TOUCHING`) nor pair a finger with what it can reach, and keeps every pair that
    touched; then one further native episode of each stream (the scripted policy's, uniform random actions),
    on a task the census did not use, touches only pairs that the MJX scene still collides."""
    from hyperjax_envs.metaworld import contacts, scene

    family = FAMILIES[name]
    full = _body_pairs(scene.mjx_scene(family.scene))
    pruned = _body_pairs(family.model(False, 50, 50))
    touching = set(contacts.TOUCHING[name])
    assert pruned == {p for p in full if p in touching or scene._finger_reachable(*p)}
    assert len(pruned) < len(full)
    rng = np.random.default_rng(1)
    for stream in ("scripted", "random"):
        missed = {p for p in native_contacts(name, split, 40, stream, rng) - pruned
                  if scene.HAND_BODY not in p}  # the hand mesh collides only with `hand_mesh_collision`
        assert not missed, (stream, missed)
    with_hand = _body_pairs(family.model(True, 50, 50))
    assert with_hand == pruned | {p for p in touching if scene.HAND_BODY in p}  # its census pairs, where it touched
