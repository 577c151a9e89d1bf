"""Lining the base up with the doorway before it drives through, from wherever ST4 left it.

APF's own ST4 leaves the base square to a push door's doorway on its centre line. An RL ST4
may leave it turned 0.6–1.1 rad and 0.1–0.2 m off the line, its front already between the
jambs; driving on from there (pure pursuit, its heading capped) jammed a front corner on the
wall. A differential drive cannot slide sideways, so the base first backs straight out along
its heading, the way it came, to ``passing.staging_depth`` behind the wall, where a turn in place
clears the wall; then it turns to face the doorway's line (``base_planner.pass_line``),
drives onto it, and turns square to the doorway: turn, drive, turn. A base a few centimetres
off the line and nearly square steers onto it as it backs out instead (``SHIFT_OFFSET``).

Only for push doors: a pull door's open leaf stands on the robot's side of the wall, in the
sweep of a turn in place.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.spatial import wrap_angle

TURN_TOLERANCE = 0.02
"""Heading error (rad) at which a turn in place is done."""
LINE_TOLERANCE = 0.01
"""Distance off the centre line (m) at which the base counts as on it."""
BACK_OUT_MAX = 2.0
"""Longest straight back-out (m): turned nearly side-on, backing out gains little depth (a base
turned 0.9 rad at the wall plane backs out 1.4 m)."""
CREEP_SPEED = 0.03
"""Slowest speed (m/s) of the proportional approaches, so that they end."""
SHIFT_OFFSET = 0.08
"""A base at most this far off the line (m), ..."""
SHIFT_YAW = 0.15
"""... and turned at most this far (rad), lines up by backing straight out and steering onto
the line as it goes (``shift``), instead of turn, drive, turn. A closer swings the released
leaf back meanwhile: after the generalist's push of a 0.75 m door, 4 cm off the line, the
full manoeuvre took 12 s and the leaf came back from 99° to 79°, into the lane."""
SHIFT_GAIN = 8.0
"""Heading (rad) per metre off the line that the shift steers to while it backs out, ..."""
SHIFT_MAX_HEADING = 0.3
"""... at most this (rad)."""
SHIFT_SPEED = 0.1
"""How fast the shift backs out (m/s): at 0.15 the heading lags the line, and 4 cm off the
base reached the full depth before it was on it."""
STAGING_TIME = 60.0
"""Longest the whole manoeuvre may take (s)."""
LINEAR_ACCELERATION = 0.5
"""Largest change of the base's speed (m/s²)."""
TURN_ACCELERATION = 0.5
"""Largest change of the base's turn rate (rad/s²): a turn in place started at full rate in
one period swung the arm at q_init so hard that the wrist read 41 N."""


def short_of_doorway(base_pose) -> bool:
  """Whether the base's axle is short of the wall's far face (the wall spans
  x ∈ ±WALL_THICKNESS/2): not yet between the jambs, or still in them."""
  return base_pose[0] < rs.WALL_THICKNESS / 2


def lined_up(base_pose, line_y: float, cfg: APFConfig) -> bool:
  """Whether the base is on the doorway's line y = ``line_y`` and square to the doorway,
  within ``passing.drive_align_offset`` and ``passing.drive_align_yaw``."""
  _, y, yaw = base_pose
  return (abs(y - line_y) <= cfg.passing.drive_align_offset
          and abs(float(wrap_angle(yaw))) <= cfg.passing.drive_align_yaw)


def needs_staging(base_pose, psi_x: int, line_y: float, cfg: APFConfig) -> bool:
  """Whether a base about to drive through a ψx door on the line y = ``line_y`` must line up
  first: a push door, the axle short of the wall's far face, and the base not lined up."""
  return psi_x > 0 and short_of_doorway(base_pose) and not lined_up(base_pose, line_y, cfg)


def needs_squaring(base_pose, psi_x: int, cfg: APFConfig) -> bool:
  """Whether a base already between a push door's jambs is turned too far to steer on
  (beyond ``base.max_heading``): driving ahead, it would swing its front into the leaf (an RL ST4
  left it 0.7–1.1 rad on 1.25–1.5 m doors); turning in place there, its corners stay clear."""
  return (psi_x > 0 and not short_of_doorway(base_pose)
          and abs(float(wrap_angle(base_pose[2]))) > cfg.base.max_heading)


class Staging:
  """Back out, turn to the centre line, drive onto it, turn square: ``(v, ω)`` per period,
  then ``done``; ``failed`` says why it gave up."""

  def __init__(self, cfg: APFConfig, base_pose, line_y: float = 0.0, square_only: bool = False):
    """``line_y``: the doorway line to end on (door frame, m); ``square_only``: only turn
    square to the doorway, in place (a base already between the jambs)."""
    self.cfg, self.line_y = cfg, float(line_y)
    off, yaw = float(base_pose[1]) - self.line_y, float(wrap_angle(base_pose[2]))
    small = abs(off) <= SHIFT_OFFSET and abs(yaw) <= SHIFT_YAW
    self.phase = "square" if square_only else ("shift" if small else "back")
    self.t = 0.0
    self.start = np.array(base_pose[:2], float)
    self.hold_yaw = float(base_pose[2])
    self.direction, self.side = 1.0, 0.0
    self.sent = (0.0, 0.0)
    self.failed = ""

  @property
  def done(self) -> bool:
    return self.phase == "done"

  def _face_the_line(self, y: float, yaw: float):
    """Turn to face the centre line (then drive ahead onto it) or away from it (then back
    onto it), whichever turn is shorter; on it already, only square up."""
    if abs(y) <= LINE_TOLERANCE:
      self.phase = "square"
      return
    self.side = float(np.sign(y))
    toward = -self.side * np.pi / 2
    ahead = abs(float(wrap_angle(toward - yaw))) <= np.pi / 2
    self.direction = 1.0 if ahead else -1.0
    self.hold_yaw = toward if ahead else float(wrap_angle(toward + np.pi))
    self.phase = "face"

  def _turn(self, yaw: float, target: float) -> float:
    """Turn rate toward ``target``: proportional, capped, and slow enough near it to stop
    there at ``TURN_ACCELERATION``."""
    err = float(wrap_angle(target - yaw))
    rate = min(self.cfg.base.heading_gain * abs(err), self.cfg.base.base_max_omega,
               np.sqrt(2 * TURN_ACCELERATION * abs(err)))
    return float(np.sign(err) * rate)

  def _speed(self, distance: float) -> float:
    """Speed for ``distance`` left, as ``_turn``'s rate, but never below ``CREEP_SPEED``."""
    speed = min(self.cfg.base.base_gain * distance, self.cfg.base.base_max_v,
                np.sqrt(2 * LINEAR_ACCELERATION * distance))
    return float(max(speed, CREEP_SPEED))

  def __call__(self, base_pose) -> tuple[float, float]:
    """``(v, ω)`` for this period, each within its acceleration of the last period's."""
    v, omega = self._wanted(base_pose)
    dt = self.cfg.control_dt
    v = float(np.clip(v, self.sent[0] - LINEAR_ACCELERATION * dt,
                      self.sent[0] + LINEAR_ACCELERATION * dt))
    omega = float(np.clip(omega, self.sent[1] - TURN_ACCELERATION * dt,
                          self.sent[1] + TURN_ACCELERATION * dt))
    self.sent = (v, omega)
    return self.sent

  @property
  def backed_out(self) -> bool:
    return self.phase not in ("back", "shift")

  def _wanted(self, base_pose) -> tuple[float, float]:
    cfg = self.cfg
    x, y, yaw = (float(c) for c in base_pose)
    y -= self.line_y  # from here on, y is measured from the line
    self.t += cfg.control_dt
    if self.t > STAGING_TIME:
      self.failed = f"could not line up with the doorway in {STAGING_TIME:.0f} s ({self.phase})"
      return 0.0, 0.0
    if self.phase == "shift":
      # Backing with the heading at δ moves the base sideways by v·sin δ (v < 0): a heading
      # toward the side it is off carries it onto the line, and straightens as it gets there.
      if abs(y) <= LINE_TOLERANCE and abs(float(wrap_angle(yaw))) < TURN_TOLERANCE:
        self.phase = "done"
        return 0.0, 0.0
      if x + cfg.passing.staging_depth > 0:
        heading = float(np.clip(SHIFT_GAIN * y, -SHIFT_MAX_HEADING, SHIFT_MAX_HEADING))
        return -SHIFT_SPEED, self._turn(yaw, heading)
      self.phase, self.hold_yaw = "back", yaw  # at the depth and not on the line: the whole way
    if self.phase == "back":
      left = x + cfg.passing.staging_depth
      if left > 0:
        if np.linalg.norm(np.array([x, y]) - self.start) > BACK_OUT_MAX:
          self.failed = (f"backed out {BACK_OUT_MAX} m and still {left:.2f} m short of the "
                         "depth where the base can turn")
          return 0.0, 0.0
        along = max(np.cos(yaw), 0.3)  # depth gained per metre backed out
        return -self._speed(left / along), self._turn(yaw, self.hold_yaw)
      self._face_the_line(y, yaw)
      return 0.0, 0.0  # a period at rest between backing out and turning
    if self.phase == "face":
      if abs(float(wrap_angle(self.hold_yaw - yaw))) >= TURN_TOLERANCE:
        return 0.0, self._turn(yaw, self.hold_yaw)
      self.phase = "cross"
    if self.phase == "cross":
      if y * self.side > LINE_TOLERANCE:  # short of the line (the sign flips past it)
        return self.direction * self._speed(abs(y)), self._turn(yaw, self.hold_yaw)
      self.phase = "square"
    if self.phase == "square":
      if abs(float(wrap_angle(yaw))) < TURN_TOLERANCE:
        self.phase = "done"
      else:
        return 0.0, self._turn(yaw, 0.0)
    return 0.0, 0.0
