"""What a policy reads and commands: the one record shared by the environment that trains it,
the export that writes it and the robot that runs it — numpy only.

``DoorEnvConfig.policy_contract()`` makes it from the training environment's settings;
``mjxdoor.export`` writes ``to_dict()`` as the policy file's ``contract`` record
(``docs/EXPORT.md``); ``Policy.load`` reads it back with ``from_dict``, which refuses a record
that is not one, naming the bad key. The order of the inputs has its one home in
``layout.observation_fields``: the record lists the fields for readers without mjxdoor, and
``from_dict`` checks they are in that order.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from mjxdoor.onboard import layout


class ContractError(ValueError):
  """A policy contract that is not one; the message names the bad key."""


ACTION_UNITS = {layout.JOINT_ACTIONS: "rad/s for the 7 joints, m/s for v, rad/s for ω",
                layout.HAND_ACTIONS: "m/s and rad/s for the hand's twist in the door frame, "
                                     "rad/s for the elbow, m/s for v, rad/s for ω"}
ACTION_RANGE = (-1.0, 1.0)
"""What the network's tanh head gives, before ``action_scale``."""

_KEYS = {"contract": ("observation", "action", "open_angle", "pull_handover_angle",
                      "wrist_guard"),
         "contract.observation": ("size", "fields"),
         "contract.action": ("space", "speed", "size", "fields", "range", "scale_to_physical",
                             "units")}
"""The keys of each table of the record, each required and none other allowed: a misspelt key
is refused, not read as its default."""


def _number(value) -> bool:
  return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class PolicyContract:
  """What a policy reads beyond the 53 readings, what its 9 actions command, and where its
  training episodes ended. The field names are the flat ones ``DoorEnvConfig`` had before its
  knobs were grouped (``envs.config.LEGACY_KEYS``: ``observe_wrench`` is now
  ``observation.wrench``): they are the exported file's format, so they stay; ``env_settings``
  names each knob as the environment's groups do."""

  observe_wrench: bool = False
  """The policy reads the wrist's wrench after the 53 readings (``layout.WRENCH_FIELD``):
  ``Policy.act`` then needs ``wrench``."""
  observe_door_signs: bool = False
  """The policy reads the door's (ψx, ψy) last (``layout.DOOR_SIGNS_FIELD``): ``Policy.act``
  then needs ``door_signs``."""
  action_space: str = layout.JOINT_ACTIONS
  """What the 9 actions command (``layout.ACTION_SPACES``)."""
  action_speed: float = 1.0
  """Fraction of the action space's velocity limits an action of ±1 commands."""
  open_angle: float | None = None
  """Door angle (rad) at which the policy's training episodes ended: beyond it the policy
  never acted, so the task stops it there. None: not recorded (a file of schema 1 without its
  environment), and the task stops it only where APF's opener sees the door open."""
  pull_handover_angle: float = 0.0
  """Door angle (rad) at which its training episodes handed pull doors over to APF; 0: it
  opens them alone."""
  wrist_guard: bool = False
  """Trained behind the wrist guard: on the robot its commands pass through ``apf.rl_guard``."""

  def __post_init__(self):
    for name in ("observe_wrench", "observe_door_signs", "wrist_guard"):
      if not isinstance(getattr(self, name), bool):
        raise ContractError(f"contract {name} must be true or false, got {getattr(self, name)!r}")
    if self.action_space not in layout.ACTION_SPACES:
      raise ContractError(f"contract action_space: unknown action space {self.action_space!r}; "
                          f"the robot runs {list(layout.ACTION_SPACES)}")
    if not _number(self.action_speed) or not 0.0 < self.action_speed <= 1.0:
      raise ContractError(f"contract action_speed must be a number in (0, 1] (a fraction of "
                          f"the velocity limits), got {self.action_speed!r}")
    if self.open_angle is not None and not (_number(self.open_angle) and self.open_angle > 0):
      raise ContractError(f"contract open_angle must be a finite angle > 0 (rad) or null, got "
                          f"{self.open_angle!r}")
    if not _number(self.pull_handover_angle) or self.pull_handover_angle < 0:
      raise ContractError(f"contract pull_handover_angle must be a finite angle >= 0 (rad), got "
                          f"{self.pull_handover_angle!r}")

  @property
  def observation_fields(self) -> list[tuple[str, int, int]]:
    """(name, start, stop) of every input, in the one order of ``layout.observation_fields``."""
    return layout.observation_fields(self.observe_door_signs, self.observe_wrench)

  @property
  def observation_size(self) -> int:
    return layout.observation_size(self.observe_door_signs, self.observe_wrench)

  @property
  def action_fields(self) -> tuple[tuple[str, int], ...]:
    return layout.action_fields(self.action_space)

  @property
  def action_scale(self) -> tuple[float, ...]:
    """Physical units per unit of action: the space's velocity limits times ``action_speed``."""
    return tuple(s * self.action_speed for s in layout.action_scale(self.action_space))

  def env_settings(self) -> dict:
    """The ``DoorEnvConfig`` settings an MJX evaluation of this policy must share with its
    training: its inputs, its actions' space and speed, the wrist guard and the pull hand-over
    (the open angle stays the evaluation's own). Dotted keys, as ``envs.make`` takes them
    (``"action.speed"``), so they merge with an evaluation's other overrides."""
    return {"observation.door_signs": self.observe_door_signs,
            "observation.wrench": self.observe_wrench,
            "action.speed": self.action_speed, "action.space": self.action_space,
            "action.wrist_guard": self.wrist_guard,
            "episode.pull_handover_angle": self.pull_handover_angle}

  def to_dict(self) -> dict:
    """The record a policy file carries (JSON types only)."""
    return {
        "observation": {"size": self.observation_size,
                        "fields": [{"name": n, "start": a, "stop": b}
                                   for n, a, b in self.observation_fields]},
        "action": {"space": self.action_space, "speed": self.action_speed,
                   "size": layout.ACTION_SIZE,
                   "fields": [{"name": n, "size": k} for n, k in self.action_fields],
                   "range": list(ACTION_RANGE), "scale_to_physical": list(self.action_scale),
                   "units": ACTION_UNITS[self.action_space]},
        "open_angle": self.open_angle, "pull_handover_angle": self.pull_handover_angle,
        "wrist_guard": self.wrist_guard}

  @classmethod
  def from_dict(cls, record) -> "PolicyContract":
    """The contract of a ``to_dict`` record, or ``ContractError`` naming the key that is
    missing, unknown or wrong (the listed fields, sizes and scales must be what the flags
    imply: they are written for readers, never read as a second source)."""
    _check_keys(record, "contract")
    obs, act = record["observation"], record["action"]
    _check_keys(obs, "contract.observation")
    _check_keys(act, "contract.action")
    names = _field_names(obs["fields"])
    known = [n for n, _, _ in layout.observation_fields(True, True)]
    unknown = [n for n in names if n not in known]
    if unknown:
      raise ContractError(f"contract.observation.fields: unknown field {unknown[0]!r}; a policy "
                          f"reads {known}")
    contract = cls(observe_wrench=layout.WRENCH_FIELD in names,
                   observe_door_signs=layout.DOOR_SIGNS_FIELD in names,
                   action_space=act["space"], action_speed=act["speed"],
                   open_angle=record["open_angle"],
                   pull_handover_angle=record["pull_handover_angle"],
                   wrist_guard=record["wrist_guard"])
    implied = contract.to_dict()
    if obs["fields"] != implied["observation"]["fields"]:
      given = [(f["name"], f["start"], f["stop"]) for f in obs["fields"]]
      raise ContractError(f"contract.observation.fields {given} are not the robot's layout "
                          f"{contract.observation_fields}")
    for key in _KEYS["contract.observation"]:
      _check_same(obs[key], implied["observation"][key], f"contract.observation.{key}")
    for key in _KEYS["contract.action"]:
      _check_same(act[key], implied["action"][key], f"contract.action.{key}",
                  f" (the {contract.action_space}-space velocity limits times speed "
                  f"{contract.action_speed:g})" if key == "scale_to_physical" else "")
    return contract

  def to_json(self) -> str:
    return json.dumps(self.to_dict(), sort_keys=True)

  @classmethod
  def from_json(cls, text: str) -> "PolicyContract":
    try:
      record = json.loads(text)
    except json.JSONDecodeError as e:
      raise ContractError(f"contract is not valid JSON ({e})") from None
    return cls.from_dict(record)


def _check_keys(table, where: str) -> None:
  if not isinstance(table, dict):
    raise ContractError(f"{where} must be a table, got {table!r}")
  want = _KEYS[where]
  missing = [k for k in want if k not in table]
  if missing:
    raise ContractError(f"{where}: missing key {missing[0]!r} (it has {sorted(table)})")
  unknown = sorted(set(table) - set(want))
  if unknown:
    raise ContractError(f"{where}: unknown key {unknown[0]!r}; a contract has {list(want)}")


def _field_names(fields) -> list:
  if not isinstance(fields, list) \
      or not all(isinstance(f, dict) and set(f) == {"name", "start", "stop"} for f in fields):
    raise ContractError("contract.observation.fields must list tables of name, start and stop, "
                        f"got {fields!r}")
  return [f["name"] for f in fields]


def _same(a, b) -> bool:
  """Equal, floats to within rounding (a record may have been written by hand)."""
  if isinstance(a, list) and isinstance(b, list):
    return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
  if isinstance(b, float) and _number(a):
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
  return type(a) is type(b) and a == b


def _check_same(value, implied, where: str, why: str = "") -> None:
  if not _same(value, implied):
    raise ContractError(f"{where} is {value!r}; the contract's settings imply {implied!r}{why}")
