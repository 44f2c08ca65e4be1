"""Task distributions by name."""

from __future__ import annotations

from collections.abc import Callable

from hyperjax_envs.core import Env
from hyperjax_envs.grid_world import GridWorld

_REGISTRY: dict[str, Callable[[], Env]] = {"grid_world": GridWorld}


def register(name: str, factory: Callable[[], Env]) -> None:
    _REGISTRY[name] = factory


def names() -> list[str]:
    return sorted(_REGISTRY)


def make(name: str, **kwargs) -> Env:
    if name not in _REGISTRY:
        raise ValueError(f"unknown environment {name!r}; valid: {', '.join(names())}")
    return _REGISTRY[name](**kwargs)


def _lazy(module: str, cls: str) -> Callable[..., Env]:
    """A factory that imports its module on first use (keeps `import hyperjax_envs` free of MuJoCo)."""

    def factory(**kwargs) -> Env:
        import importlib

        return getattr(importlib.import_module(module), cls)(**kwargs)

    return factory


# MuJoCo task distributions on MJX (envs/mujoco/, SPEC section 3)
register("cheetah_dir", _lazy("hyperjax_envs.mujoco.cheetah_dir", "CheetahDir"))
register("walker_params", _lazy("hyperjax_envs.mujoco.walker_params", "WalkerParams"))
register("ant_dir", _lazy("hyperjax_envs.mujoco.ant_dir", "AntDir"))
register("humanoid_dir", _lazy("hyperjax_envs.mujoco.humanoid_dir", "HumanoidDir"))
# Meta-World ML1 Pick-Place on MJX (envs/metaworld/; the scene needs the `metaworld` extra)
register("ml1_pick_place", _lazy("hyperjax_envs.metaworld.pick_place", "ML1PickPlace"))
