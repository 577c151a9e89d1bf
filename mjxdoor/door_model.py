"""The door's dynamics: leaf mass, hinge damping and friction, a door closer, the handle spring.

One definition for the MJX environment and the MuJoCo C robot. Pure arithmetic on floats,
numpy or jax.numpy (``xp``); the random draw maps uniform numbers to a door, so each side
draws with its own generator from the same distribution (``from_uniform``).

Where the numbers come from (docs/DOORS.md has the table):

* **Leaf.** 9–18 kg/m² (hollow-core to solid interior leaves): 14–28 kg at 0.75 m,
  28–55 kg at 1.5 m.
* **Hinge.** Damping 1–5 N·m·s/rad and friction 0.5–2 N·m (ROBOT.md "Doors").
* **Closer** (on half the doors). EN 1154 sizes the closer by the leaf's width and mass; its
  closing moment near closed is at least 9, 13, 18, 26, 37, 54, 87 N·m for sizes 1–7, and
  about a third of it at 90°. Closers are adjustable downwards, and accessibility rules (BS
  8300, Approved Document M) cap the opening force at 30 N at the handle near closed. So the
  moment near closed is drawn between size 1's minimum and the leaf's own size, below that
  cap: ``M(θ) = M0·(1 − ⅔·θ/90°)``. Its hydraulic losses (EN 1154 efficiency 60–80 %) add
  friction ``M0·(1 − η)/(1 + η)``; its valve damps closing so that the door swings shut from
  90° in 3–7 s, and its backcheck damps opening the same way past 70°.
* **Handle.** The lever's or knob's return spring (latch spring included) resists with
  0.5–2 N·m at the unlatch angle.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from mjxdoor import robot_spec as rs

MODES = ("real", "fixed")
"""``real``: a door drawn per reset from the ranges above; ``fixed``: every door the same,
as before this model (no closer, 2 N·m·s/rad, 1 N·m, 12 kg/m²), kept for comparison."""

EN1154_MAX_WIDTH = (0.75, 0.85, 0.95, 1.10, 1.25, 1.40, 1.60)
"""Largest leaf (m) of closer sizes 1–7."""
EN1154_MAX_MASS = (20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 160.0)
"""Heaviest leaf (kg) of closer sizes 1–7."""
EN1154_CLOSING_MOMENT = (9.0, 13.0, 18.0, 26.0, 37.0, 54.0, 87.0)
"""Smallest closing moment (N·m) between 0° and 4° of closer sizes 1–7."""
CLOSER_OPEN_RATIO = 1.0 / 3.0
"""A closer's moment at 90° over its moment near closed (EN 1154: 3/9 … 29/87)."""
ACCESSIBLE_OPENING_FORCE = 30.0
"""Largest opening force (N) at the handle between 0° and 30°, closer included (BS 8300)."""
CLOSER_SHARE = 0.5
"""Share of real doors that have a closer."""
AREAL_DENSITY_RANGE = (9.0, 18.0)
HINGE_DAMPING_RANGE = (1.0, 5.0)
HINGE_FRICTION_RANGE = (0.5, 2.0)
CLOSER_EFFICIENCY_RANGE = (0.6, 0.8)
CLOSING_TIME_RANGE = (3.0, 7.0)
"""Seconds a closer takes to swing the released door from 90° to closed."""
BACKCHECK_START = math.radians(70.0)
BACKCHECK_FULL = math.radians(85.0)
HANDLE_MOMENT_RANGE = (0.5, 2.0)
"""Return moment (N·m) of the handle's spring at its unlatch angle."""
UNIFORMS = 8
"""How many uniform numbers one draw takes (``from_uniform``)."""


@dataclass(frozen=True)
class DoorDynamics:
  """One door's dynamics. SI units; the closer's moment is its value near closed."""

  areal_density: float = rs.DOOR_AREAL_DENSITY
  """Leaf mass per area (kg/m²)."""
  closer_moment: float = 0.0
  """Closing moment near closed (N·m); 0: no closer."""
  closer_damping: float = 0.0
  """The closer's hydraulic damping (N·m·s/rad) against closing, and past 70° against
  opening (its backcheck)."""
  hinge_damping: float = rs.HINGE_DAMPING
  """Viscous damping of the hinge (N·m·s/rad), both ways."""
  hinge_friction: float = rs.HINGE_FRICTION
  """Dry friction of the hinge and the closer's losses (N·m)."""
  handle_spring: float = rs.HANDLE_SPRING
  """Stiffness of the handle's return spring (N·m/rad)."""

  def __post_init__(self):
    for f in dataclasses.fields(self):
      v = getattr(self, f.name)
      if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ValueError(f"door {f.name} must be a finite number, got {v!r}")
      if v < 0:
        raise ValueError(f"door {f.name} {v} must be >= 0 (a {f.name.replace('_', ' ')} "
                         "cannot be negative)")
    if self.areal_density <= 0:
      raise ValueError(f"door areal_density {self.areal_density} kg/m² must be > 0")

  def as_tuple(self) -> tuple[float, ...]:
    return tuple(getattr(self, f.name) for f in dataclasses.fields(self))

  def opening_moment(self, angle: float = 0.0) -> float:
    """Static moment (N·m) needed to start opening the door at ``angle``: closer + friction."""
    return closer_moment_at(angle, self.closer_moment) + self.hinge_friction

  def handle_force(self, width: float, angle: float = 0.0) -> float:
    """Static force (N) at the handle, pushed square to the leaf, that starts it opening."""
    return self.opening_moment(angle) / handle_radius(width)

  def describe(self, width: float) -> str:
    closer = (f"closer {self.closer_moment:.1f} N·m, {self.closer_damping:.0f} N·m·s/rad"
              if self.closer_moment > 0 else "no closer")
    return (f"{leaf_mass(width, self.areal_density):.0f} kg leaf, {closer}, hinge "
            f"{self.hinge_damping:.1f} N·m·s/rad and {self.hinge_friction:.1f} N·m; "
            f"{self.handle_force(width):.1f} N at the handle to open")


FIXED = DoorDynamics()
"""Every door alike, as before the door model: no closer."""
FIELDS = tuple(f.name for f in dataclasses.fields(DoorDynamics))


def check_mode(mode: str) -> str:
  if mode not in MODES:
    raise ValueError(f"unknown door dynamics {mode!r}; choose one of {list(MODES)}")
  return mode


def leaf_mass(width, areal_density):
  return areal_density * width * rs.DOOR_HEIGHT


def handle_radius(width):
  """Hinge axis to the handle (m)."""
  return width - rs.DOOR_GAP - rs.HANDLE_BACKSET


def closer_moment_at(angle, closer_moment, xp=math):
  """The closer's closing moment (N·m, ≥ 0) at door ``angle`` (rad)."""
  frac = _clip(angle / (math.pi / 2), 0.0, 1.0, xp)
  return closer_moment * (1.0 - (1.0 - CLOSER_OPEN_RATIO) * frac)


def hinge_torque(angle, velocity, closer_moment, closer_damping, xp=math):
  """Torque (N·m) the closer puts on the hinge, in the opening direction (so ≤ 0 at rest):
  its spring, its closing-speed valve, its backcheck. Hinge damping and friction are the
  simulator's own (joint damping and friction loss)."""
  spring = closer_moment_at(angle, closer_moment, xp)
  closing = _minimum(velocity, 0.0, xp)
  backcheck = _clip((angle - BACKCHECK_START) / (BACKCHECK_FULL - BACKCHECK_START), 0.0, 1.0, xp)
  opening = _maximum(velocity, 0.0, xp)
  return -spring - closer_damping * (closing + backcheck * opening)


def from_uniform(u, width, xp=math):
  """A real door of ``width`` (m) from ``UNIFORMS`` numbers in [0, 1): the fields of
  ``DoorDynamics`` in order (floats for ``math``, arrays for numpy and jax.numpy)."""
  lerp = lambda r, x: r[0] + (r[1] - r[0]) * x
  density = lerp(AREAL_DENSITY_RANGE, u[0])
  has_closer = u[1] < CLOSER_SHARE
  damping = lerp(HINGE_DAMPING_RANGE, u[6])
  friction = lerp(HINGE_FRICTION_RANGE, u[7])
  mass = leaf_mass(width, density)
  size = _maximum(_count_below(EN1154_MAX_WIDTH, width, xp), _count_below(EN1154_MAX_MASS, mass, xp), xp)
  size = _minimum(size, len(EN1154_CLOSING_MOMENT) - 1, xp)
  own = _take(EN1154_CLOSING_MOMENT, size, xp)
  efficiency = lerp(CLOSER_EFFICIENCY_RANGE, u[3])
  # Opening near closed takes M0 + its losses + the hinge's friction: M0·2/(1+η) + f.
  cap = (ACCESSIBLE_OPENING_FORCE * handle_radius(width) - friction) * (1.0 + efficiency) / 2.0
  hi = _maximum(_minimum(own, cap, xp), 0.0, xp)
  lo = _minimum(EN1154_CLOSING_MOMENT[0], hi, xp)
  moment = lo + (hi - lo) * u[2]
  loss = moment * (1.0 - efficiency) / (1.0 + efficiency)
  # The valve sets the closing speed: the mean net moment over 0–90° swings the door shut
  # in the drawn time.
  net = _maximum(moment * (1.0 + CLOSER_OPEN_RATIO) / 2.0 - loss - friction, 0.1 * moment, xp)
  closer_damping = net * lerp(CLOSING_TIME_RANGE, u[4]) / (math.pi / 2)
  handle_spring = lerp(HANDLE_MOMENT_RANGE, u[5]) / rs.LEVER_UNLATCH_ANGLE
  zero = 0.0 * moment
  pick = (lambda a, b: a if has_closer else b) if xp is math else (lambda a, b: xp.where(has_closer, a, b))
  return (density, pick(moment, zero), pick(closer_damping, zero), damping,
          friction + pick(loss, zero), handle_spring)


def draw(rng, width: float) -> DoorDynamics:
  """A real door of ``width`` from a numpy ``Generator``."""
  u = rng.uniform(size=UNIFORMS)
  return DoorDynamics(*(float(v) for v in from_uniform([float(x) for x in u], width)))


def of(mode: str, width: float, seed: int) -> DoorDynamics:
  """The door of ``mode`` for a run: ``fixed``, or a real one drawn from ``seed``."""
  import numpy as np
  if check_mode(mode) == "fixed":
    return FIXED
  return draw(np.random.default_rng([seed, 1154]), width)


def _clip(x, lo, hi, xp):
  return min(max(x, lo), hi) if xp is math else xp.clip(x, lo, hi)


def _minimum(a, b, xp):
  return min(a, b) if xp is math else xp.minimum(a, b)


def _maximum(a, b, xp):
  return max(a, b) if xp is math else xp.maximum(a, b)


def _count_below(limits, value, xp):
  """How many of ``limits`` lie below ``value``: the size index that fits it."""
  return sum((value > v + 1e-9) * 1 for v in limits)


def _take(table, index, xp):
  return table[int(index)] if xp is math else xp.asarray(table)[index]
