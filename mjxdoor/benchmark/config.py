"""What a benchmark runs: controllers, the width × yaw grid, episodes, door; validated up front.

Sources, later ones winning: the defaults below (the paper's grid), a ``[benchmark]`` table
of a TOML file (an ``experiments/`` file or a file of its own), then command-line flags or
``--set benchmark.key=value``.
"""
from __future__ import annotations

import dataclasses
import pathlib
from dataclasses import dataclass

from mjxdoor import experiment, overrides, paper_results
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType, OpeningType

CONTROLLERS = {
    "rl-mjx": "the RL policy in batched MJX (JAX; CPU or GPU)",
    "rl-c": "the exported numpy RL policy on the MuJoCo C robot",
    "apf": "the adaptive position-force controller (ST4) on the MuJoCo C robot",
}
RL_CONTROLLERS = ("rl-mjx", "rl-c")
REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_POLICY = REPO_ROOT / "artifacts" / "door_push_ccw.npz"
SECTION = "benchmark"


@dataclass(frozen=True)
class BenchmarkConfig:
  controllers: tuple[str, ...] = ("rl-c", "apf")
  """Controllers to evaluate, by name (``CONTROLLERS``)."""
  widths: tuple[float, ...] = paper_results.WIDTHS
  """Door widths (m) of the grid."""
  yaws: tuple[float, ...] = paper_results.YAWS
  """Initial base yaws (rad) of the grid."""
  episodes: int = 10
  """Episodes per cell; episode ``e`` uses seed ``seed + e`` (LiDAR noise, APF's draws)."""
  openings: tuple[str, ...] = (paper_results.GRID_OPENING,)
  """Opening types (``push_ccw``, ``push_cw``, ``pull_ccw``, ``pull_cw``)."""
  handle: str = "lever"
  door_dynamics: str = "real"
  """``real``: each episode's door drawn from real hardware's ranges (``mjxdoor.door_model``;
  on the C robot the same door for every controller of a cell's episode); ``fixed``: every
  door alike, no closer."""
  steps: int = 100
  """Control steps (0.2 s) per episode at most."""
  hold_time: float = rs.HOLD_TIME
  """Seconds the robot holds the door, its commands ended, after the open angle; a stop or
  collision then fails the episode (``DoorEnvConfig.episode.hold_time``). 0: judged at the open
  angle, as before the hold."""
  seed: int = 0
  policy: str | None = None
  """Exported ``.npz`` or a run directory; None: ``artifacts/door_push_ccw.npz``."""
  start_postures: str = ""
  """``rl-mjx`` only: a hand-over postures file (``mjxdoor.sim.handover``); every episode
  starts with the arm where APF's ST1–ST3 left it for a door of the same type (cycling
  through the file), as an RL ST4 takes over in the full pipeline. Empty: the grasp posture."""

  def __post_init__(self):
    norm = {"controllers": tuple(str(c) for c in self.controllers),
            "widths": tuple(float(w) for w in self.widths),
            "yaws": tuple(float(y) for y in self.yaws),
            "openings": tuple(OpeningType.parse(o).value for o in self.openings),
            "handle": HandleType.parse(self.handle).value}
    for k, v in norm.items():
      object.__setattr__(self, k, v)
    validate(self)

  def replace(self, **changes) -> "BenchmarkConfig":
    return dataclasses.replace(self, **changes)

  def to_dict(self) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(self).items() if v is not None}


def validate(cfg: BenchmarkConfig) -> None:
  """Raise ``ValueError`` naming the first problem; builds nothing."""
  if not cfg.controllers:
    raise ValueError("no controller to benchmark; choose from " + ", ".join(CONTROLLERS))
  unknown = [c for c in cfg.controllers if c not in CONTROLLERS]
  if unknown:
    raise ValueError(f"unknown controller(s) {unknown}; choose from {list(CONTROLLERS)}")
  if len(set(cfg.controllers)) != len(cfg.controllers):
    raise ValueError(f"controller named twice in {list(cfg.controllers)}")
  if not cfg.widths or not cfg.yaws:
    raise ValueError("the grid needs at least one width and one yaw")
  for name in ("widths", "yaws"):
    values = getattr(cfg, name)
    if len(set(values)) != len(values):
      raise ValueError(f"{name} {list(values)} repeat a value")
  if not cfg.openings:
    raise ValueError("no opening type given")
  if cfg.episodes < 1 or cfg.steps < 1:
    raise ValueError(f"episodes ({cfg.episodes}) and steps ({cfg.steps}) must be >= 1")
  if cfg.start_postures:
    if set(cfg.controllers) != {"rl-mjx"}:
      raise ValueError(f"start_postures is for the rl-mjx controller only, not {list(cfg.controllers)}")
    from mjxdoor.onboard import postures  # a bad file is named before any episode runs
    postures.load(postures.resolve(cfg.start_postures))
  from mjxdoor.onboard.apf.config import APFConfig  # the robot's control period
  rs.hold_periods(cfg.hold_time, APFConfig.control_dt)  # named as itself, not as a grid problem
  # The environment's own checks hold the supported ranges (one home for those numbers).
  import envs.registry
  try:
    envs.registry.config(f"door_{cfg.openings[0]}", handle=cfg.handle,
                         doors={"width_range": (min(cfg.widths), max(cfg.widths)),
                                "yaw_range": (min(cfg.yaws), max(cfg.yaws)),
                                "dynamics": cfg.door_dynamics},
                         episode={"steps": cfg.steps, "hold_time": cfg.hold_time})
  except ValueError as e:
    raise ValueError(f"grid widths {list(cfg.widths)} / yaws {list(cfg.yaws)} not supported: "
                     f"{e}") from None


def from_dict(values: dict, base: BenchmarkConfig | None = None) -> BenchmarkConfig:
  """``base`` (default: the defaults) with a ``[benchmark]`` table's values, type-checked."""
  base = base or BenchmarkConfig()
  values = dict(values)
  if "openings" not in values and "opening" in values:  # a convenience: one opening type
    op = values.pop("opening")
    values["openings"] = [op] if isinstance(op, str) else op
  checked = overrides.build(_Fields, values, SECTION)  # names unknown keys, checks types
  changes = {f.name: getattr(checked, f.name) for f in dataclasses.fields(_Fields)
             if f.name in values}
  return base.replace(**changes)


@dataclass(frozen=True)
class _Fields:
  """BenchmarkConfig's fields without validation, for type-checking a partial table."""
  controllers: tuple[str, ...] = ()
  widths: tuple[float, ...] = ()
  yaws: tuple[float, ...] = ()
  episodes: int = 1
  openings: tuple[str, ...] = ()
  handle: str = ""
  door_dynamics: str = ""
  steps: int = 1
  hold_time: float = 0.0
  seed: int = 0
  policy: str | None = None
  start_postures: str = ""


def split_sets(sets) -> tuple[dict, list[str]]:
  """``--set`` assignments: (the ``benchmark.*`` ones as a table, all the others)."""
  table, rest = {}, []
  for assignment in sets:
    key, value = overrides.parse_set(assignment)
    section, _, leaf = key.partition(".")
    if section == SECTION:
      if not leaf or "." in leaf:
        raise ValueError(f"--set {key!r}: expected benchmark.<key>")
      table[leaf] = value
    else:
      rest.append(assignment)
  return table, rest


def read_table(path) -> dict:
  """The ``[benchmark]`` table of a TOML file (an experiment name or path), or {}."""
  p = experiment.resolve_path(str(path))
  data = overrides.read_toml(p)
  table = data.get(SECTION, {})
  if not isinstance(table, dict):
    raise ValueError(f"{p}: [{SECTION}] must be a table")
  return table


def load(path=None, sets=(), **flags) -> BenchmarkConfig:
  """Defaults ← ``[benchmark]`` of ``path`` ← ``--set benchmark.*`` ← flags not None."""
  values = read_table(path) if path else {}
  if path and not values:
    raise ValueError(f"{path}: no [{SECTION}] table to read the grid from (keys: "
                     f"{[f.name for f in dataclasses.fields(BenchmarkConfig)]})")
  table, rest = split_sets(sets)
  if rest:
    raise ValueError(f"--set {rest}: benchmark takes only benchmark.<key>=<value>")
  values.update(table)
  values.update({k: v for k, v in flags.items() if v is not None})
  return from_dict(values)


def dumps(cfg: BenchmarkConfig) -> str:
  """The ``[benchmark]`` table as TOML text."""
  def value(v):
    if isinstance(v, str):
      return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, list):
      return "[" + ", ".join(value(x) for x in v) + "]"
    return repr(v)
  lines = [f"[{SECTION}]"] + [f"{k} = {value(v)}" for k, v in cfg.to_dict().items()]
  return "\n".join(lines) + "\n"
