"""Experiment files: one TOML per experiment, typed and validated before anything compiles.

```toml
[experiment]
name = "paper_push_ccw"
env = "door_push_ccw"
[env]        # overrides of envs.config.DoorEnvConfig's own knobs (opening, handle, control_dt)
[env.doors]  # its groups, as nested tables: doors, observation, action, episode, reward, physics
[sac]        # agents.sac.config.SACConfig
[train]      # agents.sac.config.TrainConfig
```
Command-line ``--set section.key=value`` overrides take TOML values (``train.num_envs=64``,
``env.doors.width_range=[0.8, 1.2]``). Unknown sections or keys and ill-typed values are errors
(``mjxdoor.overrides``, as for every config). A door environment's knobs under their flat
names of before the groups (``[env] action_speed = 0.5``: ``envs.config.LEGACY_KEYS``) are
still read, and held in their groups from then on (a run directory's ``config.toml`` is
written in the nested form).
"""
from __future__ import annotations

import dataclasses
import pathlib
from dataclasses import dataclass, field

from agents.sac.config import SACConfig, TrainConfig
from mjxdoor import overrides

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
    return envs.make(self.env, **self.env_overrides)


def _plain(d: dict) -> dict:
  return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}


def resolve_path(experiment: str) -> pathlib.Path:
  path = pathlib.Path(experiment)
  for candidate in (path, EXPERIMENTS_DIR / experiment, EXPERIMENTS_DIR / f"{experiment}.toml"):
    if candidate.is_file():
      return candidate
  known = sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml"))
  raise ValueError(f"no experiment file {experiment!r}; experiments/ has {known}")


def load(experiment: str | dict, sets: list[str] = ()) -> ExperimentConfig:
  """Read an experiment (a path, a name in experiments/, or a dict), apply ``--set`` values."""
  data = dict(experiment) if isinstance(experiment, dict) else overrides.read_toml(
      resolve_path(experiment))
  data.pop("benchmark", None)  # read by mjxdoor.benchmark (``mjxdoor run``), not by training
  data = overrides.with_sets(data, sets, SECTIONS)
  meta = data.get("experiment", {})
  unknown = sorted(set(meta) - {"name", "env"})
  if unknown:
    raise ValueError(f"unknown key(s) {unknown} in [experiment]; valid: ['env', 'name']")
  name = meta.get("name") or (pathlib.Path(str(experiment)).stem if not isinstance(experiment, dict) else "experiment")
  cfg = ExperimentConfig(name=str(name), env=str(meta.get("env", "door_push_ccw")),
                         env_overrides=data.get("env", {}),
                         sac=overrides.build(SACConfig, data.get("sac", {}), "sac"),
                         train=overrides.build(TrainConfig, data.get("train", {}), "train"))
  import envs  # validate the environment name and overrides without building anything
  from envs.config import nest_legacy_keys
  env_cfg = envs.registry.config(cfg.env, **cfg.env_overrides)
  if env_cfg is not None:  # a door environment: its overrides kept as its groups name them
    cfg = dataclasses.replace(cfg, env_overrides=nest_legacy_keys(cfg.env_overrides))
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
