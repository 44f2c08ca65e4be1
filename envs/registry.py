"""Task distributions by name.

A name is one of three things, tried in this order:

* a name registered here (`register`): `grid_world`, `cheetah_dir`, ...;
* the name of an entry point in the group `hyperjax.envs` of an installed package, e.g. in its
  pyproject.toml: `[project.entry-points."hyperjax.envs"] meta_cartpole = "my_pkg.tasks:MetaCartPole"`;
* `MODULE:FACTORY` (e.g. `my_pkg.tasks:MetaCartPole`, attribute paths allowed: `mod:Class.create`), imported
  on demand.

The factory, called with keyword arguments, returns an `Env` (envs/core.py). `resolve(name)` finds the
factory without calling it, so a name can be checked before anything is written; `make(name)` calls it and
checks that the result has the `Env` attributes. Both raise `ValueError` with a one-line message (listing the
valid names for an unknown one).
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable

from hyperjax_envs.core import Env
from hyperjax_envs.grid_world import GridWorld

ENTRY_POINT_GROUP = "hyperjax.envs"
ENV_ATTRIBUTES = ("obs_dim", "action_dim", "discrete", "episode_length", "episodes_per_trial",
                  "sample_task", "reset", "step")
MIXTURE_ATTRIBUTES = ("obs_dim", "action_dim", "discrete", "episode_length", "episodes_per_trial", "members")

_REGISTRY: dict[str, Callable[[], Env]] = {"grid_world": GridWorld}


def register(name: str, factory: Callable[[], Env]) -> None:
    _REGISTRY[name] = factory


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def names() -> list[str]:
    """Registered names and installed entry points (`MODULE:FACTORY` names are not listed)."""
    return sorted(set(_REGISTRY) | set(_entry_points()))


def _one_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def resolve(name: str) -> Callable[..., Env]:
    """The factory of the task distribution `name` (imported if need be, not called)."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    entry_points = _entry_points()
    if name in entry_points:
        try:
            factory = entry_points[name].load()
        except Exception as e:  # whatever the plug-in's import raises
            raise ValueError(f"environment {name!r}: entry point {entry_points[name].value!r} cannot be loaded "
                             f"({_one_line(e)})") from None
    elif ":" in name:
        module_name, _, attr = name.partition(":")
        if not module_name or not attr:
            raise ValueError(f"environment {name!r}: write MODULE:FACTORY, e.g. my_pkg.tasks:MetaCartPole")
        try:
            factory = importlib.import_module(module_name)
        except Exception as e:
            raise ValueError(f"environment {name!r}: cannot import {module_name!r} ({_one_line(e)})") from None
        for part in attr.split("."):
            try:
                factory = getattr(factory, part)
            except AttributeError:
                raise ValueError(f"environment {name!r}: {module_name!r} has no {attr!r}") from None
    else:
        raise ValueError(f"unknown environment {name!r}; valid: {', '.join(names())}, "
                         f"or MODULE:FACTORY (e.g. my_pkg.tasks:MetaCartPole)")
    if not callable(factory):
        raise ValueError(f"environment {name!r}: {factory!r} is not callable (a factory of an Env)")
    return factory


def make(name: str, **kwargs) -> Env:
    env = resolve(name)(**kwargs)
    required = MIXTURE_ATTRIBUTES if hasattr(env, "members") else ENV_ATTRIBUTES  # a mixture's members are Envs
    missing = [a for a in required if not hasattr(env, a)]
    if missing:
        raise ValueError(f"environment {name!r} made a {type(env).__name__}, which is not an Env "
                         f"(envs/core.py): it lacks {', '.join(missing)}")
    return env


def _lazy(module: str, cls: str, **preset) -> Callable[..., Env]:
    """A factory that imports its module on first use (keeps `import hyperjax_envs` free of MuJoCo); `preset`:
    keyword arguments it passes unless the caller gives them."""

    def factory(**kwargs) -> Env:
        import importlib

        return getattr(importlib.import_module(module), cls)(**{**preset, **kwargs})

    return factory


# MuJoCo task distributions on MJX (envs/mujoco/, SPEC section 3)
register("cheetah_dir", _lazy("hyperjax_envs.mujoco.cheetah_dir", "CheetahDir"))
register("walker_params", _lazy("hyperjax_envs.mujoco.walker_params", "WalkerParams"))
register("ant_dir", _lazy("hyperjax_envs.mujoco.ant_dir", "AntDir"))
register("humanoid_dir", _lazy("hyperjax_envs.mujoco.humanoid_dir", "HumanoidDir"))
# Meta-World ML1 Pick-Place on MJX (envs/metaworld/; the scene needs the `metaworld` extra)
register("ml1_pick_place", _lazy("hyperjax_envs.metaworld.pick_place", "ML1PickPlace"))
register("ml1_pick_place_v2", _lazy("hyperjax_envs.metaworld.pick_place", "ML1PickPlace", reward_version="v2"))
# native Meta-World stepped on the host (envs/metaworld/host.py): exact, at the host's speed
register("ml1_pick_place_native", _lazy("hyperjax_envs.metaworld.host", "NativeMetaWorld"))
register("ml10_native", _lazy("hyperjax_envs.metaworld.host", "NativeML10"))
register("ml10", _lazy("hyperjax_envs.metaworld.ml10", "ML10"))
