"""What the hand learns about the door while holding it, and where it should go next.

The grasp holds the hand rigidly on the handle, so the hand turns with the leaf. A lever or
knob may still turn in the hand about its own axis — the door normal — so the door angle is
read from that axis, fixed in the hand: its heading in the door frame changes by ψx·ψy·θ
(the hand's own heading would also change as a pressed lever springs back). The hinge is the one
point that the rotation by that angle leaves in place: from p = c + Rz(α)(p₀ − c),
c = (I − Rz(α))⁻¹ (p − Rz(α) p₀), α = ψx·ψy·θ. From it follow the radius, the arc's tangent
and the door's width — no door model is needed.

A round knob also lets the hand yaw a little about the vertical while the leaf pulls it (8°
behind the leaf at 60° on a 1.4 m door), which that hinge amplifies (16 cm off). The grasp
point itself stays on the handle, on a circle round the hinge whatever the hand's yaw: once
the hand has come a long way round, a circle fitted to its path (``fit_path``) gives the
hinge and the angle from positions alone; one fit holds the circle's centre on the hinge
line, the face of the leaf that its hinge pins stand on (x = ψx·t/2 in the door frame),
since an arc of 50–60° places a free centre poorly once the grip slides along a lever.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard import spatial

MIN_ANGLE_FOR_RADIUS = 0.12
"""Below this door angle (rad) the chord is too short for a radius worth trusting."""
RADIUS_RANGE = (0.45, 1.6)
"""Plausible hinge-to-handle radii (m) for 0.75–1.5 m doors."""
MIN_ARC_FOR_FIT = 0.5
"""A circle fitted to a shorter arc of the hand's path (rad) is not trusted."""
MAX_FIT_RESIDUAL = 0.01
"""Largest RMS distance (m) of the path from its fitted circle: beyond, the grasp slipped or
the path is no arc."""


def fit_circle(points, centre_x: float | None = None) -> tuple[np.ndarray, float, float] | None:
  """Least-squares circle through 2-D ``points`` (N, 2): centre (2,), radius, RMS residual
  (m); with ``centre_x``, the centre held on the line x = ``centre_x``. None where the
  points cannot fix the circle (too few, on a line, or all at one y for a held centre). The
  algebraic (Kåsa) fit: linear in (cx, cy, r² − |c|²), or in (cy, r² − cy²) once x is
  measured from the line; no iterations."""
  pts = np.asarray(points, float)
  held = centre_x is not None
  x0 = centre_x if held else 0.0
  x, y = pts[:, 0] - x0, pts[:, 1]
  a = np.stack([2 * y, np.ones(len(pts))] if held else [2 * x, 2 * y, np.ones(len(pts))], axis=1)
  if len(pts) < a.shape[1] or np.linalg.matrix_rank(a, tol=1e-6) < a.shape[1]:
    return None
  solution = np.linalg.lstsq(a, x * x + y * y, rcond=None)[0]
  cx = 0.0 if held else solution[0]
  cy, k = solution[-2:]
  r2 = k + cx * cx + cy * cy
  if not np.isfinite(r2) or r2 <= 0:
    return None
  centre, radius = np.array([cx + x0, cy]), float(np.sqrt(r2))
  residual = float(np.sqrt(np.mean((np.linalg.norm(pts - centre, axis=1) - radius) ** 2)))
  return centre, radius, residual


@dataclass
class DoorArc:
  psi_x: int
  psi_y: int
  start_pos: np.ndarray  # (2,) hand position in the door frame with the door closed (m)
  axis_in_hand: np.ndarray  # (3,) the handle's axis (door normal), in the hand's frame
  start_yaw: float       # heading of that axis in the door frame then (rad)
  radius_prior: float
  start_yaw_torque: float = 0.0  # the wrist's yaw torque then (N·m)
  grasp_stiffness: float = math.inf
  """The grasp's stiffness about z (N·m/rad): the leaf turns ahead of the hand by the yaw
  torque's change over it (``st3.grasp_yaw_stiffness``); inf, a rigid grasp."""

  @classmethod
  def start(cls, psi_x: int, psi_y: int, hand_pos, hand_rot, normal, radius_prior: float,
            yaw_torque: float = 0.0, grasp_stiffness: float = math.inf):
    """At the closed door: ``hand_pos`` (3,), ``hand_rot`` (3, 3) in the door frame, the
    door's horizontal normal (3,) there, and the wrist's yaw torque (N·m)."""
    n = np.asarray(normal, float)
    return cls(psi_x, psi_y, np.asarray(hand_pos)[:2].copy(), np.asarray(hand_rot).T @ n,
               float(np.arctan2(n[1], n[0])), radius_prior, float(yaw_torque),
               float(grasp_stiffness))

  @property
  def hinge_x(self) -> float:
    """The hinge line's x in the door frame (m): the pins stand on the face the leaf swings
    toward, the far face of a push door and the robot's face of a pull door."""
    return self.psi_x * rs.DOOR_THICKNESS / 2

  @property
  def rotation(self) -> int:
    """+1 when opening turns the leaf counter-clockwise seen from above."""
    return self.psi_x * self.psi_y

  def angle(self, hand_rot: np.ndarray, yaw_torque: float | None = None) -> float:
    """Estimated door angle (rad) from the hand's orientation (3, 3) in the door frame, and,
    given the wrist's ``yaw_torque`` (N·m), the grasp's twist: the hand turns only as fast
    as its yaw-torque feedback lets it, and the leaf runs ahead by the rest."""
    n = np.asarray(hand_rot) @ self.axis_in_hand
    heading = spatial.wrap_angle(np.arctan2(n[1], n[0]) - self.start_yaw)
    if yaw_torque is not None and math.isfinite(self.grasp_stiffness):
      heading = heading + (float(yaw_torque) - self.start_yaw_torque) / self.grasp_stiffness
    return float(self.rotation * heading)

  def hinge(self, hand_pos: np.ndarray, angle: float) -> np.ndarray | None:
    """Estimated hinge position (2,) in the door frame; None while the arc is too short."""
    if angle < MIN_ANGLE_FOR_RADIUS:
      return None
    a = self.rotation * angle
    rz = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    p = np.asarray(hand_pos)[:2]
    return np.linalg.solve(np.eye(2) - rz, p - rz @ self.start_pos)

  def fit_path(self, path) -> tuple[np.ndarray, float] | None:
    """Hinge (2,) and door angle (rad) from the hand's path ``path`` (N, 2) in the door frame,
    from the closed door to now: a circle fitted to it, whose centre is the hinge. None
    unless the path is an arc of a plausible radius, long enough and close to its circle.

    Two circles are fitted, one with its centre held on the hinge line and one free, and of
    those that pass, the one whose hinge lies farther toward its own side (the wider leaf)
    is taken. A grip sliding along a lever toward the hinge shrinks the path's radius, which
    brings the held centre, and the leaf's edge with it, short (by 10 cm on the 1.25 m
    Pull-CCW lever door, where the free one was right); a free centre scatters either way
    (32 cm off on the 1.5 m Pull-CW lever door, where the held one was right). Going round
    the edge, an edge put too far out costs a little reach; one put too near drives the
    hand into the leaf."""
    fits = [self._arc_of(path, fit_circle(path, centre_x))
            for centre_x in (self.hinge_x, None)]
    fits = [f for f in fits if f is not None]
    if not fits:
      return None
    return max(fits, key=lambda f: self.psi_y * f[0][1])

  def _arc_of(self, path, fit) -> tuple[np.ndarray, float] | None:
    """(hinge, angle) from one fitted circle, or None where it fails ``fit_path``'s checks."""
    if fit is None:
      return None
    centre, radius, residual = fit
    if not (RADIUS_RANGE[0] <= radius <= RADIUS_RANGE[1]) or residual > MAX_FIT_RESIDUAL:
      return None
    v0, v1 = self.start_pos - centre, np.asarray(path[-1], float)[:2] - centre
    turned = np.arctan2(v0[0] * v1[1] - v0[1] * v1[0], v0 @ v1)  # signed, counter-clockwise
    angle = float(self.rotation * turned)
    if angle < MIN_ARC_FOR_FIT:
      return None
    return centre, angle

  def radius(self, hand_pos: np.ndarray, angle: float) -> float:
    c = self.hinge(hand_pos, angle)
    if c is None:
      return self.radius_prior
    return float(np.clip(np.linalg.norm(np.asarray(hand_pos)[:2] - c), *RADIUS_RANGE))

  def tangent(self, angle: float) -> np.ndarray:
    """Unit direction (2,) the handle moves in as the door opens further, door frame."""
    return np.array([self.psi_x * np.cos(angle), self.psi_y * np.sin(angle)])

  def opening_twist(self, angle: float, radius: float, speed: float) -> np.ndarray:
    """Hand twist (6,) in the door frame that opens the door at ``speed`` (m/s) along the arc."""
    t = self.tangent(angle) * speed
    return np.array([t[0], t[1], 0.0, 0.0, 0.0, self.rotation * speed / radius])
