"""Where the fingers should close, from the handle's points and ST1's pose (per type).

The visible centroid is not the grasp point for a lever: its rosette, at the axis, holds many
of the pixels (docs/BENCHMARKS.md, ST1). The rosette lies against the door, the grip stands
off it: the points nearest the door give the lever's axis, the points farthest from it the
grip, whose end farthest from the axis is the tip; the fingers go a little short of the tip. Knob and bar are grasped at
their centroid. The point is moved from the visible surface back to the grip's axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor.door_types import HandleType

TIP_INSET = 0.04
"""Lever: fingers close this far in from the tip's end (m)."""
SLICE = 0.015
"""Half-width of the slice of points around the grasp point that fixes its height (m)."""
GRIP_RADIUS = 0.012
"""Visible surface → grip axis (m)."""
DEPTH_BAND = 0.015
"""Points within this of the nearest / farthest depth from the door are rosette / grip (m)."""


@dataclass(frozen=True)
class Grasp:
  position: np.ndarray  # (3,) base frame, m
  normal: np.ndarray    # (3,) door normal toward the robot, base frame
  lever_side: float     # lever: +1 when the tip lies to the left of its axis (the frame's +y), else −1
  lever_radius: float   # lever: axis → grasp point (m); 0 for knob and bar


def grasp_point(points: np.ndarray, centroid, normal, vertical, handle: HandleType) -> Grasp:
  """Grasp from the handle's points (N, 3) in the base frame and its ST1 pose."""
  normal = np.asarray(normal, float)
  along = np.cross(vertical, normal)
  along /= np.linalg.norm(along)
  s = (points - centroid) @ along
  side, radius, s_grasp = 1.0, 0.0, 0.0
  if handle is HandleType.LEVER:
    depth = (points - centroid) @ normal  # toward the camera: the grip stands off the door
    back = depth < depth.min() + DEPTH_BAND
    front = depth > depth.max() - DEPTH_BAND
    axis = float(np.median(s[back]))
    lo, hi = s[front].min(), s[front].max()
    tip = hi if abs(hi - axis) >= abs(lo - axis) else lo
    side = 1.0 if tip > axis else -1.0
    s_grasp = tip - side * TIP_INSET
    radius = max(abs(s_grasp - axis), 0.05)
    # ``along`` is vertical × normal; express the side in the base frame's y.
    side *= np.sign(along[1]) or 1.0
  near = np.abs(s - s_grasp) < SLICE
  surface = points[near].mean(0) if near.sum() >= 5 else centroid + s_grasp * along
  return Grasp(surface - GRIP_RADIUS * normal, normal, float(side), float(radius))
