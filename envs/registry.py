"""Named environments: ``envs.make(name, **overrides)`` and ``envs.names()``.

Open to extension: ``register(name, factory_of_config)`` adds an environment defined
elsewhere. Overrides are validated (unknown keys, out-of-range values) before any model is
built or anything compiles.
"""
from __future__ import annotations

from typing import Any, Callable

from envs.config import ANY_OPENING, DoorEnvConfig, apply_overrides

_REGISTRY: dict[str, Callable[[], DoorEnvConfig]] = {
    "door_push_ccw": lambda: DoorEnvConfig(opening="push_ccw"),
    "door_push_cw": lambda: DoorEnvConfig(opening="push_cw"),
    "door_pull_ccw": lambda: DoorEnvConfig(opening="pull_ccw"),
    "door_pull_cw": lambda: DoorEnvConfig(opening="pull_cw"),
    "door_any": lambda: DoorEnvConfig(opening=ANY_OPENING),
}


def names() -> list[str]:
  return sorted(_REGISTRY)


def register(name: str, default_config: Callable[[], DoorEnvConfig]) -> None:
  if name in _REGISTRY:
    raise ValueError(f"environment {name!r} is already registered")
  _REGISTRY[name] = default_config


def config(name: str, **overrides: Any) -> DoorEnvConfig:
  """The validated config of ``name`` with ``overrides`` (nested keys as ``reward.opening``)."""
  if name not in _REGISTRY:
    raise ValueError(f"unknown environment {name!r}; registered: {names()}")
  return apply_overrides(_REGISTRY[name](), overrides)


def make(name: str, **overrides: Any):
  from envs.door_env import DoorEnv  # heavy import (MJX) only once a config is valid
  return DoorEnv(config(name, **overrides))
