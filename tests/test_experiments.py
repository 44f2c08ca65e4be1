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


def test_mujoco_ppo_keeps_the_reference_minibatch_size_at_any_batch():
    """The reference: 16 x 200 frames per update in 4 / 2 / 1 / 2 minibatches (cheetah / walker / ant /
    humanoid). Ours keeps that minibatch size in samples at any num_envs, so gradient steps per frame match."""
    import pytest

    from hyperjax.config import ConfigError, apply_overrides

    reference = {"cheetah_dir": 4, "walker": 2, "ant_dir": 1, "humanoid_dir": 2}
    for task, n in reference.items():
        for envs in (128, 2048, 16384):
            c = apply_overrides(experiments.get(f"{task}_bias"), [f"num_envs={envs}"])
            assert c.num_envs // c.minibatches * c.num_steps == 3200 // n  # samples per gradient step
            assert c.minibatches / c.steps_per_update == pytest.approx(n / 3200)  # gradient steps per frame
    # 100 envs x 25 steps / 800 samples = 3 minibatches, which cannot split 100 envs evenly
    with pytest.raises(ConfigError, match="ppo_minibatch_samples"):
        apply_overrides(experiments.get("cheetah_dir_bias"), ["num_envs=100"])
