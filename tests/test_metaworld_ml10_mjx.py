"""ML10's MJX envs (`sawyer.Sawyer` per class) against native Meta-World: resets, and the same action sequences
replayed open loop (the native scripted policy's, then uniform random ones). Slow (each class compiles its own
MJX scene) and they need native Meta-World (`make metaworld`), so CI skips them; run one class with
`pytest tests/test_metaworld_ml10_mjx.py -m slow -k reach`.
"""

import numpy as np
import pytest
from hyperjax_envs.metaworld import native
from hyperjax_envs.metaworld.families import FAMILIES
from test_metaworld_ml10 import IMPLEMENTED, native_env, scripted_policy

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not native.available(), reason="native Meta-World is not installed (make metaworld)")]

# the pick-place port's tolerances (tests/test_metaworld.py), by observation part: hand, gripper opening, and
# the first object's position and quaternion
OBS_TOLERANCE = {"hand": (slice(0, 3), 2e-3), "gripper": (slice(3, 4), 3e-2), "object": (slice(4, 7), 3e-3),
                 "object_quat": (slice(7, 11), 6e-2)}
TASKS = (0, 17)
STEPS = 60
THRESHOLD_STEPS = 2  # steps per episode whose reward may differ by a threshold crossed a step apart
# Classes whose replay deviates, and what was measured (BENCHMARKS.md, ML10's replays; `benchmarks/replay_scene.py`
# steps the same actions through native MuJoCo on variants of the MJX scene). Door-open's once the fingers slide
# along the handle bar, where MJX's box-mesh `convex_convex` emits 4 contacts per pair, some exact duplicates, and
# native MuJoCo on the same scene emits 2 and tracks native Meta-World to step 39. The others are the finger
# boxes' 0.001 contact margin, which native MuJoCo on our scene needs to track native there and MJX's box and
# convex collisions cannot use (no contact for separated geoms): drawer-close (native's fingers push the drawer
# within their margin after reset; MJX's drawer stays put), shelf-place, sweep-into, and sweep (observations within
# tolerance, its reward off at 3 consecutive steps where THRESHOLD_STEPS allows 2); and the hand: door-close and
# lever-pull push with the hand, which collides only with `hand_mesh_collision` (then, on its 128-vertex hull, their
# hands leave the tolerance at steps 45 and 47 by 0.0066 and 0.0037 at worst). Finger boxes grown by the margin
# (`scene.inflate_box`) pass sweep's MJX replay but turn shelf-place's into a gripper failure, so the scenes keep
# the margins at 0.
DEVIATES = {"door-open-v3": "MJX's box-mesh contacts on the handle bar (4 per pair, duplicates) vs native's 2",
            "drawer-close-v3": "native's fingers push the drawer within their contact margin after reset; MJX's do not",
            "sweep-v3": "scripted: reward off at steps 42-44 (1.59-1.62 vs 2.70-2.76), observations within tolerance",
            "door-close-v3": "scripted: hand z off from step 40 (0.2262 vs 0.2284), 0.061 at worst",
            "shelf-place-v3": "scripted: block x off from step 52 (-0.0420 vs -0.0387)",
            "sweep-into-v3": "scripted: hand x off from step 45 (-0.0068 vs -0.0035), 0.010 at worst",
            "lever-pull-v3": "scripted: hand y off from step 14 (0.5149 vs 0.5123), 0.048 at worst"}
REPLAYED = [pytest.param(n, s, marks=pytest.mark.xfail(strict=True, reason=DEVIATES[n])) if n in DEVIATES else (n, s)
            for n, s in IMPLEMENTED]


def mjx_env(name: str, split: str):
    from hyperjax_envs.metaworld import tasks
    from hyperjax_envs.metaworld.sawyer import Sawyer

    vecs = tasks.ml10_rand_vecs(0, split)[name]
    return Sawyer(FAMILIES[name], tuple(map(tuple, vecs.tolist())))


@pytest.mark.parametrize("name,split", IMPLEMENTED)
def test_mjx_reset_matches_native(name, split):
    import jax

    ours = mjx_env(name, split)
    idx = np.array(TASKS)
    _, obs = jax.jit(jax.vmap(ours.reset))(jax.random.split(jax.random.key(0), len(idx)), jax.vmap(ours.task)(idx))
    for k, i in enumerate(idx):
        _, nobs, _ = native_env(name, split, int(i))
        np.testing.assert_allclose(np.asarray(obs[k]), nobs, atol=5e-4, err_msg=f"task {i}")
        np.testing.assert_allclose(np.asarray(obs[k])[:4], nobs[:4], atol=2e-5, err_msg=f"task {i}")
    assert np.all(np.asarray(obs)[:, -3:] == 0)  # goal hidden


@pytest.mark.parametrize("name,split", REPLAYED)
def test_mjx_steps_match_native(name, split):
    """Task 0 under the scripted policy's actions, task 17 under random actions, replayed through MJX: per step
    the observation parts within `OBS_TOLERANCE`; the reward within 2% of the episode's largest |reward| at every
    step but at most `THRESHOLD_STEPS` (a v2 reward jumps where a distance crosses a threshold, e.g. pick-place's
    10 within 0.05 of the goal, and a trajectory within the tolerances may cross it a step earlier or later);
    the episode's outcome (success at some step, the paper's metric) equal, and the first success within 2 steps
    of native's."""
    import jax
    import jax.numpy as jnp

    ours = mjx_env(name, split)
    rng = np.random.default_rng(0)
    actions, n_obs, n_rew, n_succ = [], [], [], []
    for kind, i in zip(("scripted", "random"), TASKS, strict=True):
        env, obs, _ = native_env(name, split, i)
        policy = scripted_policy(name)
        acts, os_, rs, ss = [], [], [], []
        for _ in range(STEPS):
            seen = np.array(obs)
            seen[-3:] = env._target_pos
            a = np.clip(policy.get_action(seen), -1, 1) if kind == "scripted" else rng.uniform(-1, 1, 4)
            obs, r, _, _, info = env.step(a)
            acts.append(a), os_.append(obs), rs.append(r), ss.append(info["success"] > 0)
        actions.append(acts), n_obs.append(os_), n_rew.append(rs), n_succ.append(ss)
    actions = jnp.asarray(np.array(actions, np.float32)).swapaxes(0, 1)  # (T, B, 4)

    @jax.jit
    def rollout(actions):
        keys = jax.random.split(jax.random.key(0), len(TASKS))
        state, _ = jax.vmap(ours.reset)(keys, jax.vmap(ours.task)(jnp.array(TASKS)))

        def body(s, a):
            s, o, r, _ = jax.vmap(ours.step)(keys, s, a)
            return s, (o, r, jax.vmap(ours.success)(s))

        return jax.lax.scan(body, state, actions)[1]

    obs, rew, succ = (np.asarray(x).swapaxes(0, 1) for x in rollout(actions))
    n_obs, n_rew = np.array(n_obs), np.array(n_rew)
    for part, (sl, tol) in OBS_TOLERANCE.items():
        for frame in (0, 18):
            cols = slice(sl.start + frame, sl.stop + frame)
            np.testing.assert_allclose(obs[..., cols], n_obs[..., cols], atol=tol, err_msg=part)
    for c, kind in enumerate(("scripted", "random")):
        off = np.flatnonzero(np.abs(rew[c] - n_rew[c]) > 0.02 * np.abs(n_rew[c]).max())
        assert len(off) <= THRESHOLD_STEPS, (kind, off, rew[c][off], n_rew[c][off])
    n_succ = np.array(n_succ)
    np.testing.assert_array_equal(succ.any(axis=1), n_succ.any(axis=1))
    for c in np.flatnonzero(n_succ.any(axis=1)):
        first, native_first = int(np.argmax(succ[c])), int(np.argmax(n_succ[c]))
        assert abs(first - native_first) <= 2, (c, first, native_first)
