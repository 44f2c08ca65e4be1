"""The size study's experiments: every (task, architecture, size) registered, and parameter counts that match
the formula of each architecture."""

from hyperjax import experiments
from hyperjax.networks.base import BASE_SIZES
from hyperjax.networks.counts import parameter_counts
from hyperjax.train import make_trial


def mlp(sizes) -> int:
    """Kernels and biases of a dense MLP with these layer widths (input first)."""
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def test_every_task_architecture_and_size_is_registered():
    registry = experiments.registry()
    for task in ("cheetah_dir", "walker"):
        for size in ("XS", "S", "M", "L", "XL", "XXL"):
            assert registry[f"size_{task}_standard_{size}"].base_size == size
        for size in ("XS", "S", "M", "L", "XL"):
            c = registry[f"size_{task}_bias_{size}"]
            assert (c.architecture, c.init, c.base_size, c.hyper_hidden) == ("hypernetwork", "bias", size, 0)
        for size in ("L", "XL"):
            for hidden in (16, 32):
                assert registry[f"size_{task}_bias_{size}_h{hidden}"].hyper_hidden == hidden
        # everything but the size is the Table 1 experiment
        assert registry[f"size_{task}_bias_XL"] == registry[f"{task}_bias"]


def test_parameter_counts_of_every_size_match_the_formula():
    for name, config in experiments.registry().items():
        if not name.startswith("size_"):
            continue
        trial = make_trial(config)
        S, A, L = trial.obs_dim, trial.action_dim, 2 * config.latent_dim
        w0, w1, w2 = BASE_SIZES[config.base_size]
        dz, h = config.latent_embedding_dim, config.hyper_hidden
        counts = parameter_counts(config, S, A)
        encoders = mlp([S, w0]) + mlp([L, dz])
        base_actor, base_critic = mlp([w0, w1, w2, A]), mlp([w0, w1, w2, 1])
        if config.architecture == "standard":
            policy = mlp([w0 + dz, w1, w2, A]) + mlp([w0 + dz, w1, w2, 1])
        else:  # a linear head per generated number from the (hidden layer's) features; a hidden layer per net
            policy = (h or dz) * (base_actor + base_critic) + (base_actor + base_critic) + 2 * (dz * h + h)
            assert (counts["generated_actor"], counts["generated_critic"]) == (base_actor, base_critic), name
        assert counts["total"] == encoders + policy + A, name  # + the Gaussian log-std
    xl = experiments.get("size_cheetah_dir_bias_XL")
    xl_counts = parameter_counts(xl, make_trial(xl).obs_dim, 6)
    assert (xl_counts["generated_actor"], xl_counts["generated_critic"]) == (99_462, 98_817)  # SPEC section 1
