"""Named environments: ``envs.make(name, **overrides)`` and ``envs.names()``.

Open to extension: ``register(name, factory_of_config)`` adds an environment defined
elsewhere. Overrides are validated (unknown keys, out-of-range values) before any model is
built or anything compiles. They name a knob in its group (``episode={"steps": 3}``,
``**{"action.speed": 0.5}``); the flat names of before the groups (``episode_steps=3``,
``envs.config.LEGACY_KEYS``) are still read.
"""
from __future__ import annotations

from typing import Any, Callable

from envs.config import ANY_OPENING, DoorEnvConfig, nest_legacy_keys
from mjxdoor.overrides import apply as apply_overrides

_REGISTRY: dict[str, Callable[[], DoorEnvConfig]] = {
    "door_push_ccw": lambda: DoorEnvConfig(opening="push_ccw"),
    "door_push_cw": lambda: DoorEnvConfig(opening="push_cw"),
    "door_pull_ccw": lambda: DoorEnvConfig(opening="pull_ccw"),
    "door_pull_cw": lambda: DoorEnvConfig(opening="pull_cw"),
    "door_any": lambda: DoorEnvConfig(opening=ANY_OPENING),
}


# Environments of other kinds: name -> factory(**overrides) returning a brax Env.
_CUSTOM: dict[str, Callable[..., Any]] = {}


def _probe(kind):
  def factory(**overrides):
    from envs.probes import ProbeEnv
    return ProbeEnv(kind, **overrides)
  return factory


for _kind in ("constant", "obs_reward", "two_step", "reach"):
  _CUSTOM[f"probe_{_kind}"] = _probe(_kind)


def names() -> list[str]:
  return sorted(_REGISTRY)


def all_names() -> list[str]:
  """Door environments and every other registered environment (probes included)."""
  return sorted([*_REGISTRY, *_CUSTOM])


def register_env(name: str, factory: Callable[..., Any]) -> None:
  """Register an environment defined outside this package: ``factory(**overrides) -> Env``."""
  if name in _REGISTRY or name in _CUSTOM:
    raise ValueError(f"environment {name!r} is already registered")
  _CUSTOM[name] = factory


def register(name: str, default_config: Callable[[], DoorEnvConfig]) -> None:
  if name in _REGISTRY:
    raise ValueError(f"environment {name!r} is already registered")
  _REGISTRY[name] = default_config


def config(name: str, **overrides: Any) -> DoorEnvConfig | None:
  """The validated config of ``name`` with ``overrides`` (nested keys as ``reward.opening``, or
  tables: ``mjxdoor.overrides``; a flat name of before the groups, as ``action_speed``, read
  as its group's knob: ``envs.config.nest_legacy_keys``); None for a custom environment,
  whose factory validates its own overrides."""
  if name in _CUSTOM:
    return None
  if name not in _REGISTRY:
    raise ValueError(f"unknown environment {name!r}; registered: {all_names()}")
  return apply_overrides(_REGISTRY[name](), nest_legacy_keys(overrides))


def make(name: str, **overrides: Any):
  if name in _CUSTOM:
    return _CUSTOM[name](**overrides)
  from envs.door_env import DoorEnv  # heavy import (MJX) only once a config is valid
  return DoorEnv(config(name, **overrides))
