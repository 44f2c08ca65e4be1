"""Look up named experiments (defined in the repo's `experiments/` folder), optionally with a preset."""

from __future__ import annotations

from hyperjax.config import Config, ConfigError


def registry() -> dict[str, Config]:
    from hyperjax_experiments import EXPERIMENTS

    return EXPERIMENTS


def presets() -> dict:
    from hyperjax_experiments import PRESETS

    return PRESETS


def default_name() -> str:
    from hyperjax_experiments import DEFAULT

    return DEFAULT


def get(name: str) -> Config:
    """The experiment `name`, or `experiment+preset`."""
    base, _, preset = name.partition("+")
    experiments = registry()
    if base not in experiments:
        raise ConfigError(f"unknown experiment {base!r}; valid experiments: {', '.join(sorted(experiments))}")
    if not preset:
        return experiments[base]
    if preset not in presets():
        raise ConfigError(f"unknown preset {preset!r} in {name!r}; valid presets: {', '.join(sorted(presets()))}")
    return presets()[preset](experiments[base])
