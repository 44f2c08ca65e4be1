"""Every named experiment is a valid config on a registered task, named as the paper's tables."""

from hyperjax_envs import names

from hyperjax import experiments
from hyperjax.report import split_name


def test_every_experiment_validates_and_its_task_exists():
    registry = experiments.registry()
    assert experiments.default_name() in registry
    for name, config in registry.items():
        assert config.validate() == config
        assert config.env in names(), name
        assert config.description, name


def test_table1_rows_exist_for_every_column():
    registry = experiments.registry()
    methods = ["standard", "kaiming", "normc", "orthogonal", "hfi", "weight", "bias", "film_normc", "film_bias"]
    for env in ("grid", "cheetah_dir", "walker", "ant_dir", "humanoid_dir"):
        for method in methods:
            name = f"{env}_{method}"
            assert name in registry, name
            assert split_name(name) == (env, method)
            config = registry[name]
            hyper = method not in ("standard",)
            assert config.lr == (1e-4 if hyper else 1e-3), name
            assert config.encoder == "varibad", name
    for env in ("cheetah_dir", "walker", "ant_dir", "humanoid_dir"):
        assert registry[f"{env}_rl2_bias"].encoder == "rl2"
        assert registry[f"{env}_standard"].base_size == "XL"


def test_every_experiment_updates_once_per_the_references_frames_per_update():
    """Per member and update: the reference's 16 processes x policy_num_steps frames, its PPO epochs and
    minibatches, VAE steps and trials per VAE batch, evaluation interval and episodes per trial
    (jacooba/hyper config/ and experiment_sets/all_envs.py)."""
    reference = {  # policy_num_steps, epochs, minibatches, VAE steps, VAE trials, eval interval, episodes
        "grid": (60, 2, 4, 3, 25, 5, 4), "cheetah_dir": (400, 2, 4, 1, 10, 25, 1), "walker": (200, 2, 2, 1, 10, 25, 2),
        "ant_dir": (200, 2, 1, 1, 10, 25, 1), "humanoid_dir": (800, 4, 2, 1, 10, 25, 2)}
    for env, (steps, epochs, minibatches, vae_steps, vae_trials, eval_every, episodes) in reference.items():
        for method in ("standard", "bias", "rl2_bias" if env != "grid" else "rl2"):
            name = f"{env}_{method}"
            c = experiments.get(name if name in experiments.registry() else "grid_rl2")
            assert c.steps_per_update == 16 * steps, name
            assert (c.ppo_epochs, c.minibatches, c.eval_every, c.eval_tasks) == (epochs, minibatches, eval_every, 16)
            assert (c.episodes_per_trial or 4) == episodes, name
            if c.encoder == "varibad":
                assert (c.vae_updates, c.vae_batch_trials) == (vae_steps, vae_trials), name
    grid = experiments.get("grid_bias")
    assert (grid.entropy_coef, grid.kl_weight, grid.adam_eps) == (0.1, 1.0, 1e-5)


def test_large_batch_preset_keeps_the_reference_minibatch_size_in_samples():
    import pytest

    from hyperjax.config import ConfigError, apply_overrides

    for task in ("cheetah_dir", "walker", "ant_dir", "humanoid_dir"):
        faithful = experiments.get(f"{task}_bias")
        large = experiments.get(f"{task}_bias+large_batch")
        assert large.num_envs == 2048 and large.steps_per_update > faithful.steps_per_update
        per_step = lambda c: c.num_envs // c.minibatches * c.num_steps  # samples per gradient step
        per_frame = lambda c: c.minibatches / c.steps_per_update  # gradient steps per frame
        assert per_step(large) == per_step(faithful)
        assert per_frame(large) == pytest.approx(per_frame(faithful))
    assert experiments.get("grid_bias+large_batch").num_envs == 64
    # 200 envs x 25 steps / 1,600 samples = 3 minibatches, which cannot split 200 envs evenly
    with pytest.raises(ConfigError, match="ppo_minibatch_samples"):
        apply_overrides(experiments.get("cheetah_dir_bias+large_batch"), ["num_envs=200"])
    with pytest.raises(ConfigError, match="unknown preset"):
        experiments.get("ant_dir_bias+huge")


def test_ml10_rows_follow_the_references_config_and_share_the_batch_equally_among_classes():
    """The six ML10 rows of Table 2 (jacooba/hyper `config/metaworld/args_ml10_varibad.py`): 1e8 frames, 8 x 600
    frames per update, 2 episodes per trial, GRU 128, latent 5, rewards and states decoded; every one of the
    10 training classes gets as many envs as every other, and every held-out class as many evaluation trials."""
    from hyperjax_envs.metaworld.ml10 import ML10

    registry = experiments.registry()
    for encoder in ("", "rl2_"):
        for method in ("standard", "hfi", "bias"):
            c = registry[f"ml10_{encoder}{method}"]
            episodes = c.episodes_per_trial or ML10().episodes_per_trial
            assert (c.env, c.frames, c.steps_per_update, episodes) == ("ml10", 10**8, 8 * 600, 2)
            assert (c.gru_size, c.encoder == ("rl2" if encoder else "varibad"), c.eval_split) == (128, True, "test")
            assert c.num_envs % 10 == 0 and c.eval_tasks % 5 == 0
            assert c.metric_window == 0.1  # the paper's ML10 figures average the last 10% of training
            if not encoder:
                assert (c.latent_dim, c.decoder) == (5, "reward+state")
