"""Native Meta-World from the compiled loop (`envs/metaworld/host.py`): a state restored into a native env
steps exactly as the env stepping on does, and the env in a jitted, member-vmapped trial loop gives what native
Meta-World gives on the same actions. Tests that need native Meta-World (`make metaworld`) skip without it."""

import jax
import numpy as np
import pytest
from hyperjax_envs.metaworld import host, native
from test_metaworld import scripted_action

needs_metaworld = pytest.mark.skipif(
    not native.available(), reason="native Meta-World is not installed (make metaworld)"
)


def test_pack_keeps_every_float64_bit_pattern():
    special = np.array([0.0, -0.0, 1.5, np.nan, np.inf, -np.inf, 5e-324, np.finfo(np.float64).max])
    noise = np.random.default_rng(0).integers(0, 2**64, 1000, dtype=np.uint64).view(np.float64)
    x = np.concatenate([special, noise]).reshape(2, -1)
    bits = host.pack(x)
    assert bits.dtype == np.uint32 and bits.shape == (2, x.shape[1] * 2)
    np.testing.assert_array_equal(host.unpack(bits).view(np.uint64), x.view(np.uint64))


@needs_metaworld
@pytest.mark.parametrize("reward_version", ["v1", "v2"])
def test_restored_steps_equal_native_stepping(reward_version):
    """Two episodes (the scripted policy to success on one task, uniform random actions beyond the action box
    on another), each step taken from the state vector alone in another native env: observation, reward and
    success equal the env stepping on, bit for bit."""
    env, tasks = native.make_ml1("train", 0, reward_version)
    goals = native.task_rand_vecs(tasks)[:, 3:]
    sim = host.NativeMetaWorld(reward_version=reward_version, workers=0)
    bits, reset_obs = sim._resets
    rng = np.random.default_rng(1)
    for task, scripted in ((2, True), (9, False)):
        env.set_task(tasks[task])
        obs, _ = env.reset()
        np.testing.assert_array_equal(reset_obs[task], obs.astype(np.float32))
        state, succeeded = bits[task:task + 1], False
        for t in range(500):
            action = (scripted_action(obs, goals[task]) if scripted else rng.uniform(-1.5, 1.5, 4)).astype(np.float32)
            obs, reward, _, _, info = env.step(action.astype(np.float64))
            state, o, r, s = host.step_native(sim.env_name, reward_version, state, action[None])
            np.testing.assert_array_equal(o[0], obs.astype(np.float32), err_msg=f"task {task} step {t}")
            assert (r[0], s[0]) == (np.float32(reward), bool(info["success"])), f"task {task} step {t}"
            succeeded |= s[0]
        assert succeeded == scripted  # the success path was exercised, and random actions do not reach it


@needs_metaworld
def test_env_in_a_jitted_member_vmapped_trial_loop_equals_native():
    """2 members x 6 envs of 20-step episodes, 2 per trial, 45 steps (an episode end, then a trial end and new tasks),
    stepped in a jitted scan by two worker processes: every env's observations, rewards and successes equal
    a native env run through the same tasks and actions, reset where the trial wrapper reset."""
    import jax
    from hyperjax_envs import Trial

    trial = Trial(host.NativeMetaWorld(workers=2, episode_length=20))
    members, n, steps = 2, 6, 45
    keys = jax.random.split(jax.random.key(0), (members, n))
    actions = jax.random.uniform(jax.random.key(1), (steps, members, n, 4), minval=-1.2, maxval=1.2)

    @jax.jit
    def run(keys, actions):
        def member(keys, actions):
            state, _ = trial.reset_batch(keys)

            def body(s, a):
                s2, ts = trial.step_batch(s, a)
                return s2, (ts, s.task.index)

            return jax.lax.scan(body, state, actions)[1]

        return jax.vmap(member, in_axes=(0, 1))(keys, actions)

    ts, task = jax.tree.map(np.asarray, run(keys, actions))  # leaves (members, steps, n, ...)
    assert ts.done.sum() == members * n and ts.episode_done.sum() == members * n * 2  # at steps 20 and 40
    env, tasks = native.make_ml1("train", 0, "v1")
    actions = np.asarray(actions)
    for m in range(members):
        for i in range(n):
            for t in range(steps):
                if t == 0 or ts.episode_done[m, t - 1, i]:
                    env.set_task(tasks[task[m, t, i]])
                    env.reset()
                obs, reward, _, _, info = env.step(actions[t, m, i].astype(np.float64))
                np.testing.assert_array_equal(ts.next_obs[m, t, i, :39], obs.astype(np.float32))
                assert ts.reward[m, t, i] == np.float32(reward) and ts.success[m, t, i] == bool(info["success"])
    assert len(set(task[:, 0].ravel()) | set(task[:, -1].ravel())) > 1


@needs_metaworld
def test_bad_fields_are_refused():
    with pytest.raises(ValueError, match="split"):
        host.NativeMetaWorld(split="val")
    with pytest.raises(ValueError, match="reward_version"):
        host.NativeMetaWorld(reward_version="v3")


@needs_metaworld
def test_training_on_native_meta_world_resumes_bit_identically(tmp_path):
    """The ML1 trainer on the native env (small networks, 2 chunks): a run that lost its last checkpoint
    and resumed ends in the same state as one that never stopped (the native state is in the checkpoint)."""
    import shutil

    from hyperjax import experiments
    from hyperjax.analysis import load_run
    from hyperjax.runner import run

    config = experiments.get("ml1_pick_place_bias").replace(
        env="ml1_pick_place_native", frames=2 * 8 * 25, num_envs=8, num_steps=25, gru_size=8, base_size="XS",
        latent_dim=2, vae_buffer_trials=4, vae_batch_trials=2, updates_per_chunk=1, eval_every=0,
        checkpoint_every=1, checkpoint_min_seconds=0, description="tiny native ML1")
    a, b = tmp_path / "a", tmp_path / "b"
    run("tiny", config, 1, a, progress=False)
    shutil.copytree(a, b)
    shutil.rmtree(b / "checkpoints" / "2")
    lines = (b / "metrics.csv").read_text().splitlines()
    (b / "metrics.csv").write_text("\n".join(lines[:2]) + "\n")  # header + chunk 0
    (b / "summary.json").unlink()
    assert run("tiny", config, 1, b, resume=True, progress=False)["resumed_from_chunk"] == 1
    ended, resumed = load_run(a), load_run(b)
    assert ended.step == resumed.step == 2
    for x, y in zip(jax.tree.leaves(ended.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(np.asarray(ended.state.env.trial_state.env_state.bits),
                              np.asarray(load_run(a, step=1).state.env.trial_state.env_state.bits))  # the envs moved


@needs_metaworld
def test_every_ml10_class_steps_as_native_from_restored_states():
    """Each of ML10's fifteen classes (v2 rewards): the reset observations of its first and last task, and 100
    steps of random actions on one task taken from the state vector alone, equal native ML10's env bit for
    bit."""
    from hyperjax_envs.metaworld.tasks import ML10_TEST, ML10_TRAIN

    rng = np.random.default_rng(2)
    for split, names in (("train", ML10_TRAIN), ("test", ML10_TEST)):
        for cls in host.NativeML10(split=split, workers=0).members:
            env, tasks = native.make_ml10(cls.env_name, split)
            bits, reset_obs = cls._resets
            for task in (0, 49):
                env.set_task(tasks[task])
                obs, _ = env.reset()
                np.testing.assert_array_equal(reset_obs[task], obs.astype(np.float32), err_msg=cls.env_name)
            state = bits[49:]
            for t in range(100):
                action = rng.uniform(-1, 1, 4).astype(np.float32)
                obs, reward, _, _, info = env.step(action.astype(np.float64))
                state, o, r, s = host.step_native(cls.env_name, "v2", state, action[None])
                np.testing.assert_array_equal(o[0], obs.astype(np.float32), err_msg=f"{cls.env_name} step {t}")
                assert (r[0], s[0]) == (np.float32(reward), bool(info["success"])), f"{cls.env_name} step {t}"
        assert [m.env_name for m in host.NativeML10(split=split).members] == list(names)
