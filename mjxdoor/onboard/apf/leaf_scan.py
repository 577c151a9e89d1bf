"""Where a released leaf stands, from the base's LiDAR.

Once the hand lets go of a pull door, nothing it holds tells where the leaf is. The LiDAR sees
the leaf's handle face from the robot's side: each return in the leaf's sweep (between the
hinge and its free edge, from closed to past open) lies on the leaf at its angle. A closer
swings a released leaf shut within seconds; seen shut, the pull has failed, whatever the hand
is doing.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs

MIN_RETURNS = 8
"""Returns in the sweep needed to place the leaf: a 1 m leaf 1.5 m away gives about 70 (0.5°
beams); the arm's shadow or one stray beam give a few."""
SWEEP = (-0.1, 1.9)
"""Angles (rad, from closed, in the leaf's opening sense) that the leaf can stand at: past its
100° stop a little either way for the LiDAR's noise."""
HINGE_CLEARANCE = 0.2
"""Returns nearer the hinge than this (m) are left out: the jamb and the hinge-side wall meet
the leaf there at every angle."""
EDGE_CLEARANCE = 0.05
"""... and returns beyond the leaf's free edge less this (m): the latch jamb stands there."""


def scan_points_door(ranges, angles, base_pose) -> np.ndarray:
  """The scan's returns (N, 2) in the door frame, from the base's pose (x, y, yaw)."""
  ranges, angles = np.asarray(ranges, float), np.asarray(angles, float)
  hit = np.isfinite(ranges)
  x, y, yaw = (float(v) for v in base_pose)
  origin = np.array([x, y]) + rs.LIDAR_XYZ[0] * np.array([np.cos(yaw), np.sin(yaw)])
  heading = yaw + angles[hit]
  return origin + ranges[hit, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)


def leaf_angle(points_door, hinge, closed_dir, rotation: int, width: float) -> float | None:
  """The leaf's angle (rad, 0 closed) from LiDAR returns ``points_door`` (N, 2): the median
  angle about ``hinge`` of those in its sweep, measured from ``closed_dir`` (the closed leaf's
  direction from the hinge) in the sense ``rotation`` (ψx·ψy) the leaf opens; None when too
  few returns fall there to say."""
  v = np.asarray(points_door, float) - np.asarray(hinge, float)[:2]
  u = np.asarray(closed_dir, float)
  radius = np.linalg.norm(v, axis=1)
  phi = rotation * np.arctan2(u[0] * v[:, 1] - u[1] * v[:, 0], v @ u)
  inside = ((radius > HINGE_CLEARANCE) & (radius < width - EDGE_CLEARANCE)
            & (phi > SWEEP[0]) & (phi < SWEEP[1]))
  if inside.sum() < MIN_RETURNS:
    return None
  return float(np.median(phi[inside]))
