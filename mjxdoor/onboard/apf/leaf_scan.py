"""Where a released leaf stands, from the base's LiDAR.

Once the hand lets go of a pull door, nothing it holds tells where the leaf is. The LiDAR sees
the leaf's handle face from the robot's side: each return in the leaf's sweep (between the
hinge and its free edge, from closed to past open) lies on the leaf at its angle. A closer
swings a released leaf shut within seconds; seen shut, the pull has failed, whatever the hand
is doing.
"""
from __future__ import annotations

from typing import NamedTuple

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


def _about_hinge(points_door, hinge, closed_dir, rotation: int):
  """Each point's distance (m) from ``hinge`` and angle (rad) about it from ``closed_dir``,
  in the sense ``rotation`` the leaf opens."""
  v = np.asarray(points_door, float) - np.asarray(hinge, float)[:2]
  u = np.asarray(closed_dir, float)
  return (np.linalg.norm(v, axis=1),
          rotation * np.arctan2(u[0] * v[:, 1] - u[1] * v[:, 0], v @ u))


def leaf_angle(points_door, hinge, closed_dir, rotation: int, width: float,
               min_returns: int = MIN_RETURNS) -> float | None:
  """The leaf's angle (rad, 0 closed) from LiDAR returns ``points_door`` (N, 2): the median
  angle about ``hinge`` of those in its sweep, measured from ``closed_dir`` (the closed leaf's
  direction from the hinge) in the sense ``rotation`` (ψx·ψy) the leaf opens; None when fewer
  than ``min_returns`` fall there to say."""
  radius, phi = _about_hinge(points_door, hinge, closed_dir, rotation)
  inside = ((radius > HINGE_CLEARANCE) & (radius < width - EDGE_CLEARANCE)
            & (phi > SWEEP[0]) & (phi < SWEEP[1]))
  if inside.sum() < min_returns:
    return None
  return float(np.median(phi[inside]))


LINE_BAND = 0.025
"""Returns within this (m) of the fitted leaf line are the leaf's; the LiDAR's noise is about
1 cm at 2 m."""
ANGLE_WINDOW = 0.3
"""How far (rad) from the expected angle about the expected hinge a return may lie to count
as the leaf's before the line is fitted: the estimate the pull hands over is off by 5–10°."""
MIN_WALL_ANGLE = 0.25
"""Below this angle (rad) the leaf lies too near the wall's plane for its line to cross the
hinge line at a trustworthy point."""


class LeafLine(NamedTuple):
  """A leaf placed by the LiDAR alone (door frame)."""
  hinge: np.ndarray
  """Where the leaf's face meets the hinge line x = ``hinge_x`` (2,)."""
  angle: float
  """Its angle (rad, 0 closed, in the sense it opens)."""
  edge: float
  """How far its free edge lies from the hinge (m): the farthest return along it."""


def leaf_line(points_door, hinge_guess, closed_dir, rotation: int, angle_guess: float,
              hinge_x: float, max_width: float) -> LeafLine | None:
  """The leaf's face as a line fitted to the returns near where the pull left it (about
  ``hinge_guess`` at ``angle_guess``), crossed with the hinge line x = ``hinge_x``: hinge,
  angle and free edge measured, not inferred from the hand's path. A grip that slid along a
  lever bends that path, and the hinge fitted to it read a 1.25 m leaf as 1.35 m. None
  when too few returns fall there, or the leaf lies too near the wall's plane."""
  p = np.asarray(points_door, float)
  u = np.asarray(closed_dir, float)
  radius, phi = _about_hinge(p, hinge_guess, u, rotation)
  near = ((radius > HINGE_CLEARANCE) & (radius < max_width + 0.15)
          & (np.abs(phi - angle_guess) < ANGLE_WINDOW))
  for _ in range(2):  # fit, then refit to the returns near the first line
    if near.sum() < MIN_RETURNS:
      return None
    centre = p[near].mean(axis=0)
    _, _, vt = np.linalg.svd(p[near] - centre, full_matrices=False)
    direction = vt[0]
    off = np.abs((p - centre) @ np.array([-direction[1], direction[0]]))
    near = near & (off < LINE_BAND)
  if near.sum() < MIN_RETURNS or abs(direction[0]) < np.sin(MIN_WALL_ANGLE):
    return None
  hinge = centre + (hinge_x - centre[0]) / direction[0] * direction
  if (p[near] - hinge).mean(axis=0) @ direction < 0:
    direction = -direction  # from the hinge toward the leaf
  angle = float(rotation * np.arctan2(u[0] * direction[1] - u[1] * direction[0], direction @ u))
  return LeafLine(hinge, angle, float(np.max((p[near] - hinge) @ direction)))
