"""Look up named experiments (defined in the repo's `experiments/` folder)."""

from __future__ import annotations

from hyperjax.config import Config, ConfigError


def registry() -> dict[str, Config]:
    from hyperjax_experiments import EXPERIMENTS

    return EXPERIMENTS


def default_name() -> str:
    from hyperjax_experiments import DEFAULT

    return DEFAULT


def get(name: str) -> Config:
    experiments = registry()
    if name not in experiments:
        raise ConfigError(f"unknown experiment {name!r}; valid experiments: {', '.join(sorted(experiments))}")
    return experiments[name]
