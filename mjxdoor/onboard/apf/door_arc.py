"""What the hand learns about the door while holding it, and where it should go next.

The grasp holds the hand rigidly on the handle, so the hand turns with the leaf. A lever or
knob may still turn in the hand about its own axis — the door normal — so the door angle is
read from that axis, fixed in the hand: its heading in the door frame changes by ψx·ψy·θ
(the hand's own heading would also change as a pressed lever springs back). The hinge is the one
point that the rotation by that angle leaves in place: from p = c + Rz(α)(p₀ − c),
c = (I − Rz(α))⁻¹ (p − Rz(α) p₀), α = ψx·ψy·θ. From it follow the radius, the arc's tangent
and the door's width — no door model is needed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor.onboard import spatial

MIN_ANGLE_FOR_RADIUS = 0.12
"""Below this door angle (rad) the chord is too short for a radius worth trusting."""
RADIUS_RANGE = (0.45, 1.6)
"""Plausible hinge-to-handle radii (m) for 0.75–1.5 m doors."""


@dataclass
class DoorArc:
  psi_x: int
  psi_y: int
  start_pos: np.ndarray  # (2,) hand position in the door frame with the door closed (m)
  axis_in_hand: np.ndarray  # (3,) the handle's axis (door normal), in the hand's frame
  start_yaw: float       # heading of that axis in the door frame then (rad)
  radius_prior: float

  @classmethod
  def start(cls, psi_x: int, psi_y: int, hand_pos, hand_rot, normal, radius_prior: float):
    """At the closed door: ``hand_pos`` (3,), ``hand_rot`` (3, 3) in the door frame and the
    door's horizontal normal (3,) there."""
    n = np.asarray(normal, float)
    return cls(psi_x, psi_y, np.asarray(hand_pos)[:2].copy(), np.asarray(hand_rot).T @ n,
               float(np.arctan2(n[1], n[0])), radius_prior)

  @property
  def rotation(self) -> int:
    """+1 when opening turns the leaf counter-clockwise seen from above."""
    return self.psi_x * self.psi_y

  def angle(self, hand_rot: np.ndarray) -> float:
    """Estimated door angle (rad) from the hand's orientation (3, 3) in the door frame."""
    n = np.asarray(hand_rot) @ self.axis_in_hand
    return float(self.rotation * spatial.wrap_angle(np.arctan2(n[1], n[0]) - self.start_yaw))

  def hinge(self, hand_pos: np.ndarray, angle: float) -> np.ndarray | None:
    """Estimated hinge position (2,) in the door frame; None while the arc is too short."""
    if angle < MIN_ANGLE_FOR_RADIUS:
      return None
    a = self.rotation * angle
    rz = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    p = np.asarray(hand_pos)[:2]
    return np.linalg.solve(np.eye(2) - rz, p - rz @ self.start_pos)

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
