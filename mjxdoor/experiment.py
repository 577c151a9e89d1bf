"""Experiment files: one TOML per experiment, typed and validated before anything compiles.

```toml
[experiment]
name = "paper_push_ccw"
env = "door_push_ccw"
[env]        # overrides of envs.config.DoorEnvConfig (nested tables for reward, physics)
[sac]        # agents.sac.config.SACConfig
[train]      # agents.sac.config.TrainConfig
```
Command-line ``--set section.key=value`` overrides take TOML values (``train.num_envs=64``,
``env.width_range=[0.8, 1.2]``). Unknown sections or keys and ill-typed values are errors.
"""
from __future__ import annotations

import dataclasses
import pathlib
import tomllib
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from agents.sac.config import SACConfig, TrainConfig

EXPERIMENTS_DIR = pathlib.Path(__file__).resolve().parent.parent / "experiments"
SECTIONS = ("experiment", "env", "sac", "train")


@dataclass(frozen=True)
class ExperimentConfig:
  name: str
  env: str = "door_push_ccw"
  env_overrides: dict = field(default_factory=dict)
  sac: SACConfig = field(default_factory=SACConfig)
  train: TrainConfig = field(default_factory=TrainConfig)

  def to_dict(self) -> dict:
    return {"experiment": {"name": self.name, "env": self.env}, "env": dict(self.env_overrides),
            "sac": _plain(dataclasses.asdict(self.sac)),
            "train": _plain(dataclasses.asdict(self.train))}

  def make_env(self):
    import envs
    return envs.make(self.env, **_flatten(self.env_overrides))


def _plain(d: dict) -> dict:
  return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}


def _flatten(d: dict, prefix: str = "") -> dict:
  out = {}
  for k, v in d.items():
    if isinstance(v, dict):
      out.update(_flatten(v, f"{prefix}{k}."))
    else:
      out[f"{prefix}{k}"] = v
  return out


def _check_type(name: str, value: Any, annotation) -> Any:
  origin = typing.get_origin(annotation)
  args = typing.get_args(annotation)
  if origin in (typing.Union, types.UnionType):
    if value is None and type(None) in args:
      return None
    errors = []
    for a in (a for a in args if a is not type(None)):
      try:
        return _check_type(name, value, a)
      except ValueError as e:
        errors.append(str(e))
    raise ValueError(errors[0])
  if origin is tuple:
    if not isinstance(value, (list, tuple)):
      raise ValueError(f"{name} must be a list, got {value!r}")
    inner = args[0] if args else Any
    return tuple(_check_type(f"{name}[]", v, inner) for v in value)
  if annotation is bool:
    if not isinstance(value, bool):
      raise ValueError(f"{name} must be true or false, got {value!r}")
    return value
  if annotation is int:
    if isinstance(value, bool) or not isinstance(value, int):
      raise ValueError(f"{name} must be an integer, got {value!r}")
    return value
  if annotation is float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)
  if annotation is str:
    if not isinstance(value, str):
      raise ValueError(f"{name} must be a string, got {value!r}")
  return value


def build(cls, values: dict, section: str):
  """``cls(**values)`` with unknown keys and ill-typed values reported by name."""
  hints = typing.get_type_hints(cls)
  fields = {f.name for f in dataclasses.fields(cls)}
  unknown = sorted(set(values) - fields)
  if unknown:
    raise ValueError(f"unknown key(s) {unknown} in [{section}]; valid: {sorted(fields)}")
  checked = {k: _check_type(f"{section}.{k}", v, hints[k]) for k, v in values.items()}
  return cls(**checked)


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


def resolve_path(experiment: str) -> pathlib.Path:
  path = pathlib.Path(experiment)
  for candidate in (path, EXPERIMENTS_DIR / experiment, EXPERIMENTS_DIR / f"{experiment}.toml"):
    if candidate.is_file():
      return candidate
  known = sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml"))
  raise ValueError(f"no experiment file {experiment!r}; experiments/ has {known}")


def load(experiment: str | dict, sets: list[str] = ()) -> ExperimentConfig:
  """Read an experiment (a path, a name in experiments/, or a dict), apply ``--set`` values."""
  if isinstance(experiment, dict):
    data = {k: dict(v) for k, v in experiment.items()}
  else:
    path = resolve_path(experiment)
    try:
      data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
      raise ValueError(f"{path}: not valid TOML: {e}") from None
  data.pop("benchmark", None)  # read by mjxdoor.benchmark (``mjxdoor run``), not by training
  unknown = sorted(set(data) - set(SECTIONS))
  if unknown:
    raise ValueError(f"unknown section(s) {unknown}; valid: {list(SECTIONS)}")
  for assignment in sets:
    key, value = parse_set(assignment)
    section, _, rest = key.partition(".")
    if section not in SECTIONS or not rest:
      raise ValueError(f"--set {key!r}: the key must start with one of {list(SECTIONS)}")
    table = data.setdefault(section, {})
    *parents, leaf = rest.split(".")
    for p in parents:
      table = table.setdefault(p, {})
    table[leaf] = value
  meta = data.get("experiment", {})
  unknown = sorted(set(meta) - {"name", "env"})
  if unknown:
    raise ValueError(f"unknown key(s) {unknown} in [experiment]; valid: ['env', 'name']")
  name = meta.get("name") or (pathlib.Path(str(experiment)).stem if not isinstance(experiment, dict) else "experiment")
  cfg = ExperimentConfig(name=str(name), env=str(meta.get("env", "door_push_ccw")),
                         env_overrides=data.get("env", {}),
                         sac=build(SACConfig, data.get("sac", {}), "sac"),
                         train=build(TrainConfig, data.get("train", {}), "train"))
  import envs  # validate the environment name and overrides without building anything
  env_cfg = envs.registry.config(cfg.env, **_flatten(cfg.env_overrides))
  cfg.train.check_against(env_cfg)
  return cfg


def toml_value(v) -> str:
  """One TOML value: bool, string, number or (nested) list."""
  if isinstance(v, bool):
    return "true" if v else "false"
  if isinstance(v, str):
    return '"' + v.replace('"', '\\"') + '"'
  if isinstance(v, (list, tuple)):
    return "[" + ", ".join(toml_value(x) for x in v) + "]"
  return repr(v)


def toml_dumps(sections: dict) -> str:
  """TOML text of {section: {key: value or sub-table}} (sub-tables as [section.key])."""
  def table(name, d, out):
    out.append(f"[{name}]")
    out.extend(f"{k} = {toml_value(v)}" for k, v in d.items() if not isinstance(v, dict))
    out.append("")
    for k, v in d.items():
      if isinstance(v, dict):
        table(f"{name}.{k}", v, out)

  out: list[str] = []
  for section, d in sections.items():
    table(section, d, out)
  return "\n".join(out)


def dumps(cfg: ExperimentConfig) -> str:
  """TOML text of a config (for the run directory)."""
  return toml_dumps(cfg.to_dict())
