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
