"""Named experiments: each a frozen `hyperjax.config.Config` with a one-line description.

`EXPERIMENTS[name]` is what `hyperjax run name` trains; modules here add to it by domain.
"""

from __future__ import annotations

from hyperjax_experiments import grid, grid_rl2, mujoco

from hyperjax.config import Config

EXPERIMENTS: dict[str, Config] = {}
for _module in (grid, grid_rl2, mujoco):
    for _name, _config in _module.EXPERIMENTS.items():
        if _name in EXPERIMENTS:
            raise ValueError(f"experiment {_name!r} defined twice")
        EXPERIMENTS[_name] = _config.validate()

DEFAULT = "grid_bias"  # what `make run` trains (at 2e6 frames)
