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
