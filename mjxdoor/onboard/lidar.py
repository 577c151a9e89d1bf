"""LiDAR scan to the 20 front sectors of the observation, and the base footprint per sector.

Works on a scan of any number of beams; numpy by default, jax.numpy through ``xp``.
"""
from __future__ import annotations

import math

import numpy as np

from mjxdoor import robot_spec as rs

FRONT_MIN = -math.pi / 2  # sector 0 starts at the robot's right


def beam_angles(rays_per_sector: int, sectors: int = rs.LIDAR_SECTORS) -> np.ndarray:
  """Beam angles (rad, base frame) spread evenly inside each front sector."""
  width = math.pi / sectors
  offsets = (np.arange(rays_per_sector) + 0.5) / rays_per_sector * width
  starts = FRONT_MIN + np.arange(sectors) * width
  return (starts[:, None] + offsets[None, :]).reshape(-1)


def sector_min(ranges, angles, sectors: int = rs.LIDAR_SECTORS, max_range=rs.LIDAR_MAX_RANGE,
               xp=np):
  """Closest return in each front sector; beams behind the robot are ignored.

  ``ranges`` (..., n) in metres with no-return beams as ``inf`` or above ``max_range``;
  ``angles`` (n,) in the base frame, counter-clockwise from straight ahead.
  """
  angles = np.asarray(angles)
  wrapped = (angles + math.pi) % (2 * math.pi) - math.pi
  idx = np.floor((wrapped - FRONT_MIN) / (math.pi / sectors)).astype(int)
  inside = (idx >= 0) & (idx < sectors)
  ranges = xp.minimum(ranges, max_range)
  if xp is np and np.ndim(ranges) == 1:  # one scan on the robot: a single scatter-min
    out = np.full(sectors, float(max_range))
    np.minimum.at(out, idx[inside], ranges[inside])
    return out
  cols = []
  for s in range(sectors):
    mask = inside & (idx == s)
    if not mask.any():
      cols.append(xp.full(ranges.shape[:-1], max_range, dtype=ranges.dtype))
    else:
      cols.append(xp.min(ranges[..., np.nonzero(mask)[0]], axis=-1))
  return xp.stack(cols, axis=-1)


def footprint_ranges(angles) -> np.ndarray:
  """Distance from the LiDAR to the edge of the base's rectangular footprint along each beam."""
  angles = np.asarray(angles, dtype=np.float64)
  lx = rs.LIDAR_XYZ[0]
  front = rs.BASE_LENGTH_FRONT - lx
  half = rs.ROBOT_WIDTH / 2
  c, s = np.cos(angles), np.abs(np.sin(angles))
  with np.errstate(divide="ignore"):
    to_front = np.where(c > 1e-9, front / np.maximum(c, 1e-9), np.inf)
    to_side = np.where(s > 1e-9, half / np.maximum(s, 1e-9), np.inf)
  return np.minimum(to_front, to_side)


def clear_ahead(ranges, angles, half_width: float, min_returns: int,
                curvature: float = 0.0) -> float:
  """How far ahead of the LiDAR (m, along the base's heading) an obstacle stands in the lane
  ``half_width`` either side of the path the base turns onto (``curvature`` ω/v, 1/m, left
  positive; the lane's centre at y = curvature·x²/2): the ``min_returns``-th nearest return
  inside it, or inf if fewer fall there. A shut leaf across a doorway fills the lane with
  returns; a jamb at its edge, or one noisy beam, gives a few."""
  ranges, angles = np.asarray(ranges, float), np.asarray(angles, float)
  hit = np.isfinite(ranges)
  r = np.where(hit, ranges, 0.0)
  x, y = r * np.cos(angles), r * np.sin(angles)
  inside = hit & (x > 0.0) & (np.abs(y - 0.5 * curvature * x ** 2) <= half_width)
  ahead = np.sort(x[inside])
  return float(ahead[min_returns - 1]) if ahead.size >= min_returns else math.inf

