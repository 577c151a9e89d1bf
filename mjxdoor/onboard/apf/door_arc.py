"""What the hand learns about the door while holding it, and where it should go next.

The grasp holds the hand rigidly on the handle, so the hand turns with the leaf: the door
angle is the hand's yaw change in the door frame (θ = ψx·ψy·Δyaw), and the chord the hand
has travelled gives the hinge radius, R = |p − p₀| / (2 sin(θ/2)). From ψx, ψy, θ and R
follow the arc's tangent (ψx cos θ, ψy sin θ) and the hinge, hence the door's width — no
door model is needed.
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
  start_pos: np.ndarray  # (2,) hand position in the door frame when the arc began (m)
  start_yaw: float       # hand yaw in the door frame then (rad)
  radius_prior: float

  @property
  def rotation(self) -> int:
    """+1 when opening turns the leaf counter-clockwise seen from above."""
    return self.psi_x * self.psi_y

  def angle(self, hand_yaw: float) -> float:
    """Estimated door angle (rad) from the hand's yaw in the door frame."""
    return float(self.rotation * spatial.wrap_angle(hand_yaw - self.start_yaw))

  def radius(self, hand_pos: np.ndarray, angle: float) -> float:
    if angle < MIN_ANGLE_FOR_RADIUS:
      return self.radius_prior
    chord = float(np.linalg.norm(np.asarray(hand_pos)[:2] - self.start_pos))
    return float(np.clip(chord / (2 * np.sin(angle / 2)), *RADIUS_RANGE))

  def tangent(self, angle: float) -> np.ndarray:
    """Unit direction (2,) the handle moves in as the door opens further, door frame."""
    return np.array([self.psi_x * np.cos(angle), self.psi_y * np.sin(angle)])

  def hinge(self, hand_pos: np.ndarray, angle: float, radius: float) -> np.ndarray:
    """Estimated hinge position (2,) in the door frame."""
    c, s = np.cos(self.rotation * angle), np.sin(self.rotation * angle)
    outward = np.array([[c, -s], [s, c]]) @ np.array([0.0, -self.psi_y])  # hinge → handle
    return np.asarray(hand_pos)[:2] - radius * outward

  def opening_twist(self, angle: float, radius: float, speed: float) -> np.ndarray:
    """Hand twist (6,) in the door frame that opens the door at ``speed`` (m/s) along the arc."""
    t = self.tangent(angle) * speed
    return np.array([t[0], t[1], 0.0, 0.0, 0.0, self.rotation * speed / radius])
