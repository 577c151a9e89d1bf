"""A pull door the base holds open: the paper's block ("the mobile robot moves forward to
block the door from closing and release the end-effector"), then the pass backwards.

Let go of at 50–65°, a closer's leaf is shut in 2–4 s, long before the hand is round its free
edge (docs/FINDINGS.md, "Closers and the pass"). So the hand keeps the handle and swings the
leaf on (to 85°, a bar's rigid grasp to 68°: ``swing_for``) while the base goes round beyond
the free edge, turned toward the hinge side, until its front corner stands in the leaf's way
home (``block_pose``). Let go there, the leaf comes to rest on that corner. The hand unhooks,
the arm folds, and the base turns on in place, away from the door: its side pushes the leaf
on toward its stop, and the base backs through the doorway along that side
(``ReverseThrough``). The leaf rides on the base's side and closes behind it. Only the base
touches the leaf, and softly (``robot_spec.LEAF_ON_BASE_MAX_FORCE``). A doorway too narrow to
back through keeps the push from inside (``can_block``), and a hand that cannot swing the leaf
on lets go where it is and pushes it from inside (``pull_then_push``).

Door frame as ``pull_then_push``'s: ``u`` runs from the hinge along the leaf to its free edge,
``a`` is the closed door's normal into the door; both turn with the leaf by ψx·ψy·θ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType
from mjxdoor.onboard.apf import base_planner
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.pass_through import Q_INIT
from mjxdoor.onboard.apf.readings import Readings
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, joint_move, rot_z
from mjxdoor.onboard.spatial import wrap_angle

@dataclass(frozen=True)
class Swing:
  """How far the hand swings the leaf, and how the base goes round, for one kind of grasp."""
  angle: float
  """The hand swings the leaf to this angle before it lets go (rad)."""
  yaw: float
  """How far the blocking base is turned from square to the door, toward the hinge side (rad)."""
  settle_time: float
  """How long the hand holds the leaf at ``angle`` (s) so that the base settles on its pose
  before the hand lets go."""
  holding_turn: bool
  """Whether the base turns no faster than ``base.hold_max_omega`` while the hand holds the
  leaf (else ``base.base_max_omega``)."""

  @property
  def rest_angle(self) -> float:
    """Where the released leaf comes to rest on the base's corner (rad)."""
    return self.angle - REST_BELOW


REST_BELOW = np.radians(2.0)
"""The released leaf comes to rest this far (rad) below the swing's angle: 82–84° on 0.9–1.5 m
Pull-CCW lever doors swung to 85° (docs/FINDINGS.md)."""
HOOKED = Swing(angle=np.radians(85.0), yaw=np.radians(80.0), settle_time=2.0, holding_turn=False)
"""A lever's or a knob's grasp. The closer's backcheck (70–85°) brakes the leaf at 85°, and the
leaf that comes to rest on the base leaves the doorway wide open. Holding the handle at
75–85°, the arm reaches it from beyond the free edge only with the base turned 68–90° toward
the hinge side (joint 6 near its limit: docs/FINDINGS.md, "The block"). The base turns at up
to 0.5 rad/s to keep pace with the hand: held to 0.25, it lagged on 1.25–1.5 m doors and met
the leaf (11 of 12 such lever doors touched)."""
RIGID = Swing(angle=np.radians(68.0), yaw=np.radians(70.0), settle_time=6.0, holding_turn=True)
"""A bar's grasp, rigid: it stalls the swing near 70° (the wrist's 117.6 N at 72°), and every
turn of the base twists the wrist. Swung to 68° with the base turned 70° and turning at
``hold_max_omega``, the base holds every bar door of issue 34's grid (30 of 30 pulls, real
doors); turning at 0.5 rad/s, the wrist passed 90 N on 14 of them and the leaf met the base or
the arm on 11 more; settling 2 s instead of 6, the base was still turning when the hand let
go: 8 leaves of 0.75–0.9 m shut, 6 wider ones met it. Turned less far than for a lever, the
base meets the held leaf's edge with its front face and stops against it (55 N over a period
on the 1.1 m Pull-CCW door, under the 90 N bound); with its corner 5 cm from the edge instead
of ``CORNER_INSET``, clear of the held leaf, all 8 leaves of 0.75–0.9 m with a closer slipped
past it (docs/FINDINGS.md)."""


def swing_for(handle) -> Swing:
  """The swing for the grasp of ``handle`` (a ``HandleType`` or its name; None: a lever)."""
  bar = handle is not None and HandleType.parse(handle) is HandleType.BAR
  return RIGID if bar else HOOKED


HINGE_DISAGREEMENT = 0.03
"""The block swings the leaf about the LiDAR's hinge where it lies this far (m) from the one
fitted to the grasp point's path. After APF's own pull the path's is within 2 mm and the
LiDAR's within 5 mm; after a policy's, whose grip slides along a lever, the path's was 8–10 cm
off (docs/FINDINGS.md)."""
CORNER_INSET = 0.12
"""The base's front corner stands this far (m) in from the leaf's free edge..."""
CORNER_GAP = 0.05
"""... and this far (m) off the leaf's inner face at the swing's ``rest_angle``. Farther (0.09, 0.13), and
the leaf meets the base lower (80°, 78° against 82°) and knocks it as hard (144, 148 N within
a physics step against 139 N)."""
REST_TOLERANCE = np.radians(20.0)
"""While the hand unhooks, a leaf the LiDAR reads more than this (rad) below the swing's
``rest_angle`` is not held by the base: a base still turning when the hand let go left a 0.9 m
bar door swinging shut through 49° and 43° (0.4 s apart, 80–89 returns each)..."""
REST_RETURNS = 20
"""... where at least this many returns place it. One resting on the base's corner is seen at
a graze, when at all: 7 returns at 67° on a 1.1 m bar door; and 4 returns on the leaf at 80°
with 4 on the latch-side wall read 43° on a 0.75 m lever door."""
PAST_CORNER = np.radians(8.0)
"""Once the swing is done, a leaf the LiDAR reads this far (rad) below the swing's
``rest_angle`` has not passed the base's corner, and would shut past it: the hand lets go
there to push it on from inside. The LiDAR reads a held leaf 2–3° low."""
HOLD_TOLERANCE = 0.1
"""Where the LiDAR does not see the leaf, the hand may lag its target on the handle's arc by
this much (m) once the swing is done: more, and the leaf is not where the block needs it."""
LET_GO_TIME = 0.6
"""How long the fingers take to open (s)."""
UNHOOK_BACK = 0.12
"""The hand backs off the handle's face this far (m) along −a, ..."""
UNHOOK_OUT = 0.25
"""... then moves this far (m) along the leaf, out past its free edge, before the arm folds."""
UNHOOK_TIME = 3.0
"""How long the unhooking takes (s): 1 s back, 1.5 s out, 0.5 s to settle."""
FOLD_TIME = 20.0
"""Longest the arm may take to fold back to q_init (s)."""
TURN_SPEED = 0.25
"""How fast the base turns away from the door (rad/s): its side sweeps the leaf on ahead."""
REVERSE_SPEED = 0.2
"""How fast the base backs through the doorway (m/s). The leaf's edge slides along the base's
side: the faster, the harder it knocks (1.1 m door, 13.8 N·m closer: 139 N within one physics
step at 0.3 m/s, 102 N at 0.2; 12 N over a control period at either)."""
REVERSE_TIME = 20.0
"""Longest the base may take to back through (s)."""
STEER_GAIN = 2.0
"""Heading gain (1/s) of the base backing through ..."""
LANE_GAIN = 4.0
"""... and its gain on the distance to the doorway's line (1/(m·s)). The base must be on the
line before its side reaches the leaf's hinge end, where the leaf cannot swing away: at 1.5
(the heading's gain) a 0.75 m door's hinge end knocked the base's side with 204 N."""
PASS_MARGIN = 0.04
"""The base backs through only a doorway this much (m) wider than itself, its side pushing
the leaf to about 90°."""
MAX_STEER = 0.4
"""Largest turn rate (rad/s) while backing through."""


def can_block(width: float) -> bool:
  """Whether the base can hold open a leaf of ``width`` (m): only if the doorway with the leaf
  at 90°, where the base's side pushes it backing through, is ``PASS_MARGIN`` wider than the
  robot (0.75 m: 0.71 m)."""
  return rs.clear_width(width, np.pi / 2) >= rs.ROBOT_WIDTH + PASS_MARGIN


def leaf_axes(angle: float, rotation: int, u0, a0) -> tuple[np.ndarray, np.ndarray]:
  """The leaf's ``u`` and ``a`` (door frame, (2,) each) at door ``angle`` (rad)."""
  r = rot_z(rotation * angle)[:2, :2]
  return r @ np.asarray(u0, float), r @ np.asarray(a0, float)


def block_pose(hinge, width: float, rotation: int, u0, a0, swing: Swing = HOOKED) -> np.ndarray:
  """The base pose (x, y, yaw; door frame) that stops a leaf of ``width`` hinged at ``hinge``
  from closing: turned ``swing.yaw`` toward the hinge side, its front corner on the leaf's
  side of the doorway, ``CORNER_INSET`` in from the free edge and ``CORNER_GAP`` off the
  inner face of the leaf as it stands at ``swing.rest_angle``."""
  u, a = leaf_axes(swing.rest_angle, rotation, u0, a0)
  corner = (np.asarray(hinge, float) + (width - CORNER_INSET) * u
            + (rs.DOOR_THICKNESS + CORNER_GAP) * a)
  yaw = -rotation * swing.yaw
  front_corner = rot_z(yaw)[:2, :2] @ np.array([rs.BASE_LENGTH_FRONT,
                                                rotation * rs.ROBOT_WIDTH / 2])
  return np.r_[corner - front_corner, yaw]


def swung(pos, rot, hinge, by: float, rotation: int) -> tuple[np.ndarray, np.ndarray]:
  """A hand pose (door frame) carried round ``hinge`` with the leaf by ``by`` (rad)."""
  rz = rot_z(rotation * by)
  out = np.array(pos, float)
  out[:2] = np.asarray(hinge, float) + rz[:2, :2] @ (out[:2] - hinge)
  return out, rz @ rot


def track_pose(pose, goal, cfg: APFConfig, max_omega: float | None = None) -> tuple[float, float]:
  """(v, ω) that bring a differential-drive base at ``pose`` toward ``goal`` (x, y, yaw): ahead
  or back along its heading by the error there, turning by the heading error and by the error
  across it (a differential drive corrects sideways only while it moves), at most
  ``max_omega`` (rad/s; default ``base.base_max_omega``)."""
  b = cfg.base
  x, y, yaw = pose
  c, s = np.cos(yaw), np.sin(yaw)
  dx, dy = goal[0] - x, goal[1] - y
  ahead, across = c * dx + s * dy, -s * dx + c * dy
  v = float(np.clip(b.base_gain * ahead, -b.base_max_v, b.base_max_v))
  omega = b.heading_gain * float(wrap_angle(goal[2] - yaw)) + b.heading_gain * across * np.sign(v)
  limit = b.base_max_omega if max_omega is None else max_omega
  return v, float(np.clip(omega, -limit, limit))


class ReverseThrough:
  """PASS for a leaf the base holds open (``PullThenPush`` handed it over blocked): fold the
  arm where the base stands, turn on in place away from the door until the base faces
  straight back from the doorway, and back through along the doorway's line to
  ``passing.pass_distance`` past the wall. The LiDAR faces the way the robot came: the way
  back is the doorway that ST3 and ST4 measured."""

  def __init__(self, cfg: APFConfig, psi_y: int):
    self.cfg = cfg
    self.line_y = base_planner.pass_line(psi_y)
    self.drive_until = cfg.passing.pass_distance
    self.phase, self.t = "fold", 0.0

  def __call__(self, r: Readings) -> Step:
    cfg = self.cfg
    self.t += cfg.control_dt
    x, y, yaw = r.base_pose
    away = float(wrap_angle(np.pi - yaw))  # to facing straight back from the doorway
    if self.phase == "fold":
      cmd, err = joint_move(r, Q_INIT, cfg)
      if err < cfg.passing.home_tolerance:
        self.phase, self.t = "turn", 0.0
      elif self.t > FOLD_TIME:
        return Step(cmd, FAILED, f"the arm did not fold back in {FOLD_TIME:.0f} s")
      return Step(cmd)
    if self.phase == "turn":
      # Turned 70–80° toward the hinge side, the short way round to facing back is away
      # from the door: it sweeps the base's side onto the leaf's inner face.
      omega = float(np.clip(cfg.base.heading_gain * away, -TURN_SPEED, TURN_SPEED))
      cmd, _ = joint_move(r, Q_INIT, cfg, base=(0.0, omega))
      if abs(away) < cfg.passing.drive_align_yaw:
        self.phase, self.t = "reverse", 0.0
      return Step(cmd)
    # Backing with the heading at π + δ moves the base sideways by −v·δ: steer δ toward the line.
    omega = STEER_GAIN * away + LANE_GAIN * (self.line_y - y)
    base = (-REVERSE_SPEED, float(np.clip(omega, -MAX_STEER, MAX_STEER)))
    cmd, _ = joint_move(r, Q_INIT, cfg, base=base)
    if x >= self.drive_until:
      return Step(cmd, DONE, f"backed through the doorway: base at x = {x:.2f} m")
    if self.t > REVERSE_TIME:
      return Step(cmd, FAILED, f"did not back through the doorway in {REVERSE_TIME:.0f} s")
    return Step(cmd)
