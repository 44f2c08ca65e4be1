"""Named experiments: each a frozen `hyperjax.config.Config` with a one-line description.

`EXPERIMENTS[name]` is what `hyperjax run name` trains; modules here add to it by domain. A preset
changes a registered experiment for another purpose: `name+preset` (e.g. `ant_dir_bias+large_batch`)
is `PRESETS[preset](EXPERIMENTS[name])`.
"""

from __future__ import annotations

from hyperjax_experiments import grid, grid_rl2, metaworld, mujoco, size_study

from hyperjax.config import Config

EXPERIMENTS: dict[str, Config] = {}
for _module in (grid, grid_rl2, mujoco, metaworld, size_study):
    for _name, _config in _module.EXPERIMENTS.items():
        if _name in EXPERIMENTS:
            raise ValueError(f"experiment {_name!r} defined twice")
        EXPERIMENTS[_name] = _config.validate()


def large_batch(config: Config) -> Config:
    """The throughput layout: many more envs per update than the reference, at the reference's PPO minibatch
    size in samples (so its gradient steps per frame), fewer updates per frame."""
    if config.env == "grid_world":
        return config.replace(**grid.LARGE_BATCH)
    samples = config.steps_per_update // config.minibatches
    return config.replace(**mujoco.LARGE_BATCH, ppo_minibatch_samples=samples)


PRESETS = {"large_batch": large_batch}
DEFAULT = "grid_bias"  # what `make run` trains (at 2e6 frames)
