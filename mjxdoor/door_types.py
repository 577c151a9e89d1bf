"""Door opening types and handle types, and the geometry each implies.

Conventions (world frame, z up): the wall lies in the plane x = 0 and the robot starts on the
x < 0 side facing +x. ψx = +1 for a push door (the leaf swings into x > 0), −1 for pull.
ψy = +1 when the handle moves to the robot's left (+y) as the door opens, so the hinge is on
the left. CW/CCW is the leaf's rotation seen from above. These follow the paper's worked
examples (Push-CCW: ψx = ψy = 1; Push-CW: ψx = 1, ψy = −1; Pull-CW: ψx = −1, ψy = 1), by
which the door is CCW iff ψx·ψy = 1. (The paper's ST3 sentence, restated in SPEC §1, says
the opposite; it contradicts all three of its examples, which we follow.)
"""
from __future__ import annotations

import enum


class OpeningType(enum.Enum):
  PUSH_CCW = "push_ccw"
  PUSH_CW = "push_cw"
  PULL_CCW = "pull_ccw"
  PULL_CW = "pull_cw"

  @property
  def psi_x(self) -> int:
    """+1 push, −1 pull."""
    return 1 if self.value.startswith("push") else -1

  @property
  def rotation_sign(self) -> int:
    """+1 when opening turns the leaf counter-clockwise seen from above."""
    return 1 if self.value.endswith("_ccw") else -1

  @property
  def psi_y(self) -> int:
    """+1 when the handle moves to the robot's left while opening; the hinge side's sign."""
    return self.psi_x * self.rotation_sign

  @classmethod
  def parse(cls, name: "str | OpeningType") -> "OpeningType":
    if isinstance(name, cls):
      return name
    try:
      return cls(str(name).lower().replace("-", "_"))
    except ValueError:
      raise ValueError(
          f"unknown opening type {name!r}; choose one of {[t.value for t in cls]}") from None


class HandleType(enum.Enum):
  """Handle classes of the paper: 1 lever (press down), 2 knob (twist), 3 bar (no latch)."""

  LEVER = "lever"
  KNOB = "knob"
  BAR = "bar"

  @property
  def class_id(self) -> int:
    return {"lever": 1, "knob": 2, "bar": 3}[self.value]

  @classmethod
  def parse(cls, name: "str | HandleType") -> "HandleType":
    if isinstance(name, cls):
      return name
    try:
      return cls(str(name).lower())
    except ValueError:
      raise ValueError(
          f"unknown handle type {name!r}; choose one of {[t.value for t in cls]}") from None


OPENING_TYPES = tuple(OpeningType)
