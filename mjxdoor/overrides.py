"""The one loader and override path of every config: experiment, environment, SAC, APF,
segmentation and benchmark alike.

* ``check(name, value, annotation)``: a value as its field's annotation holds it, or a
  ValueError naming the field;
* ``build(cls, table, section)``: a dataclass from a TOML table;
* ``apply(cfg, changes)``: a frozen dataclass tree with dotted-key changes (``"reward.opening"``,
  or nested tables) made;
* ``parse_set("train.num_envs=64")``, ``with_sets(tables, sets, sections)`` and ``read_toml``:
  the files and the command line's ``--set KEY=VALUE``.

Unknown keys are refused by name with the keys there are, so a misspelt knob never falls back
to its default unseen. Ranges and rules between fields stay in each dataclass's
``__post_init__``: this module checks only that a value is of its field's kind. Standard
library and numpy alone, as ``mjxdoor.onboard`` (the robot's APF config) imports it.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import numbers
import pathlib
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

_BOOLS = (bool, np.bool_)
"""A flag's types: Python's and numpy's (a value read from an array)."""


@functools.cache
def field_types(cls) -> dict[str, Any]:
  """``cls``'s fields, in their order, → their annotations resolved (``"float"`` → float)."""
  hints = typing.get_type_hints(cls)
  return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def leaf_types(cls, prefix: str = "") -> dict[str, Any]:
  """Every field of ``cls`` that is no dataclass, by dotted name (``"st1.detection_retries"``),
  → its annotation; a nested dataclass's fields under its name."""
  out = {}
  for name, kind in field_types(cls).items():
    if dataclasses.is_dataclass(kind):
      out.update(leaf_types(kind, f"{prefix}{name}."))
    else:
      out[f"{prefix}{name}"] = kind
  return out


def check(name: str, value: Any, annotation: Any) -> Any:
  """``value`` as a field annotated ``annotation`` holds it; ValueError naming ``name`` if it
  is not of that kind.

  A flag must be a bool and a number a number: a TOML string or a 1 would otherwise pass as
  a truthy flag, a flag as a count. An ``int`` takes integers only, a ``float`` any number
  (kept as a float); a ``tuple[...]`` takes a list, each item checked; ``X | None`` takes
  None; a dataclass takes itself, or a table of its fields. Numpy scalars count as Python's.
  Other annotations are left to the dataclass's own checks.
  """
  origin, args = typing.get_origin(annotation), typing.get_args(annotation)
  if origin in (typing.Union, types.UnionType):
    if value is None and type(None) in args:
      return None
    errors = []
    for kind in (a for a in args if a is not type(None)):
      try:
        return check(name, value, kind)
      except ValueError as e:
        errors.append(e)
    raise errors[0]
  if origin is tuple:
    return _tuple(name, value, args)
  if annotation is bool:
    if not isinstance(value, _BOOLS):
      raise ValueError(f"{name} must be True or False (TOML: true or false), got {value!r}")
    return bool(value)
  if annotation in (int, float) and isinstance(value, _BOOLS):
    raise ValueError(f"{name} must be a number, got {value!r}")  # a switch given to a count
  if annotation is int:
    if not isinstance(value, numbers.Integral):
      raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(value)
  if annotation is float:
    if not isinstance(value, numbers.Real):
      raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)
  if annotation is str:
    if not isinstance(value, str):
      raise ValueError(f"{name} must be a string, got {value!r}")
    return value
  if dataclasses.is_dataclass(annotation):
    if isinstance(value, Mapping):
      return build(annotation, value, name)
    if not isinstance(value, annotation):
      knobs = ", ".join(field_types(annotation))
      raise ValueError(f"{name} is a group: give it a whole {annotation.__name__}, or change "
                       f"its knobs as {name}.KNOB ({knobs})")
  return value


def _tuple(name: str, value: Any, args: tuple) -> tuple:
  """``value`` (a list, a tuple or a 1-d array) as ``tuple[args]``, each item checked."""
  if isinstance(value, np.ndarray) and value.ndim == 1:
    value = value.tolist()
  if not isinstance(value, (list, tuple)):
    raise ValueError(f"{name} must be a list, got {value!r}")
  if not args or (len(args) == 2 and args[1] is Ellipsis):
    kinds = [args[0] if args else Any] * len(value)
  elif len(value) != len(args):
    raise ValueError(f"{name} must be a list of {len(args)}, got {list(value)!r}")
  else:
    kinds = list(args)
  return tuple(check(f"{name}[{i}]", v, k) for i, (v, k) in enumerate(zip(value, kinds)))


def unknown_keys(owner: str, cls, keys: list[str], prefix: str = "") -> ValueError:
  """The error for ``keys`` that ``cls`` (named ``owner`` to the user, its keys' names
  starting ``prefix``) has not, listing those it has in their order, and how to reach a
  nested group's."""
  kinds = field_types(cls)
  groups = [name for name, kind in kinds.items() if dataclasses.is_dataclass(kind)]
  lost = [k.partition(".")[0] for k in keys if "." in k]  # a dotted key's unknown group
  msg = f"unknown key(s) {[prefix + k for k in keys]}: "
  if lost:
    msg += f"{owner} has no group {', '.join(map(repr, lost))}; "
  msg += f"{owner} has {', '.join(kinds)}"
  if groups:
    msg += f"; a nested key is GROUP.KNOB with GROUP one of {', '.join(groups)}"
  return ValueError(msg)


def build(cls, values: Mapping[str, Any], section: str):
  """``cls(**values)`` from the TOML table ``[section]``, unknown keys and ill-typed values
  refused by name (``section.key``)."""
  kinds = field_types(cls)
  unknown = [k for k in values if k not in kinds]
  if unknown:
    raise unknown_keys(f"[{section}]", cls, unknown)
  return cls(**{k: check(f"{section}.{k}", v, kinds[k]) for k, v in values.items()})


def apply(cfg, changes: Mapping[str, Any], path: str = ""):
  """``cfg`` (a frozen dataclass) with ``changes`` made, each by name: a field
  (``"control_dt"``), a dotted name into a nested group (``"reward.opening"``), or a group
  with a table of its own changes (``{"reward": {"opening": 3.0}}``); a group may also be given
  whole. Unknown keys raise ValueError listing those there are; values are checked by
  ``check``, then by the dataclasses' own ``__post_init__``. ``path``: ``cfg``'s own dotted
  name within the tree, for the messages."""
  kinds = field_types(type(cfg))
  prefix = f"{path}." if path else ""
  unknown = [k for k in changes if k.partition(".")[0] not in kinds]
  if unknown:
    raise unknown_keys(path or type(cfg).__name__, type(cfg), unknown, prefix)
  direct: dict[str, Any] = {}
  nested: dict[str, dict[str, Any]] = {}
  for key, value in changes.items():
    head, dot, rest = key.partition(".")
    group = dataclasses.is_dataclass(kinds[head])
    if dot and not group:
      raise ValueError(f"config key {prefix + head!r} has no sub-keys (got {prefix + key!r})")
    if dot or (group and isinstance(value, Mapping)):
      nested.setdefault(head, {}).update({rest: value} if dot else value)
    else:
      direct[head] = check(prefix + head, value, kinds[head])
  for head, items in nested.items():
    direct[head] = apply(direct.get(head, getattr(cfg, head)), items, prefix + head)
  return dataclasses.replace(cfg, **direct)


def parse_set(assignment: str) -> tuple[str, Any]:
  """``"train.num_envs=64"`` -> ("train.num_envs", 64); values are TOML, bare words strings."""
  key, sep, raw = assignment.partition("=")
  if not sep or not key.strip():
    raise ValueError(f"--set needs key=value, got {assignment!r}")
  try:
    value = tomllib.loads(f"v = {raw.strip()}")["v"]
  except tomllib.TOMLDecodeError:
    value = raw.strip()
  return key.strip(), value


def with_sets(tables: Mapping[str, Any], sets: Iterable[str], sections: Iterable[str]) -> dict:
  """A copy of ``tables`` (a TOML file's, by section) with each ``--set section.key=value``
  put in place (``env.reward.opening=3`` into a nested table); a section not among
  ``sections`` is refused, in the file or in a ``--set``."""
  sections = list(sections)
  unknown = sorted(set(tables) - set(sections))
  if unknown:
    raise ValueError(f"unknown section(s) {unknown}; valid: {sections}")
  out = copy.deepcopy(dict(tables))
  for assignment in sets:
    key, value = parse_set(assignment)
    section, _, rest = key.partition(".")
    if section not in sections or not rest:
      raise ValueError(f"--set {key!r}: the key must start with one of {sections}")
    table = out.setdefault(section, {})
    *parents, leaf = rest.split(".")
    for p in parents:
      table = table.setdefault(p, {})
      if not isinstance(table, dict):
        raise ValueError(f"--set {key!r}: {p!r} is a value, not a table")
    table[leaf] = value
  return out


def read_toml(path) -> dict:
  """A TOML file's tables; ValueError naming the file if it is not valid TOML."""
  path = pathlib.Path(path)
  try:
    return tomllib.loads(path.read_text(encoding="utf-8"))
  except tomllib.TOMLDecodeError as e:
    raise ValueError(f"{path}: not valid TOML: {e}") from None
