"""ST1 handle pose from a segmentation mask and a depth image (SPEC §7) — numpy only.

mask → masked depth → point cloud through the camera intrinsics → position (centroid of the
handle's points) and orientation (a RANSAC plane fit, its normal and its vertical axis) →
base frame through T_base_cam. A handle is a few centimetres of curved metal, too small for
a plane of its own at range, so the plane is fitted to the surface it is mounted on: a ring
of pixels around the mask. Camera frame convention is MuJoCo's (OpenGL): x right,
y up, the camera looking along −z.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_POINTS = 30
"""Fewer masked pixels with valid depth than this: no handle (never a guessed pose)."""
RING_PIXELS = 30
"""Width of the ring around the mask whose depth gives the mounting plane: wide enough that
at 2.5 m (9 mm of depth noise) the plane still tilts less than 5° (12 pixels let a knob's
normal err by 6.6°, ``python -m mjxdoor.sim.st1_benchmark``)."""


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
  """Square binary dilation by ``radius`` pixels (separable running maximum)."""
  out = mask.astype(bool)
  for axis in (0, 1):
    # Pad with False rather than np.roll: a mask touching one border must not grow in at
    # the opposite one.
    n = out.shape[axis]
    pad = [(0, 0), (0, 0)]
    pad[axis] = (radius, radius)
    padded = np.pad(out, pad)
    grown = out.copy()
    for shift in range(-radius, radius + 1):
      grown |= np.take(padded, np.arange(radius + shift, radius + shift + n), axis=axis)
    out = grown
  return out


class NoHandle(ValueError):
  """The image does not show a handle the estimator can trust."""


@dataclass(frozen=True)
class Intrinsics:
  fx: float
  fy: float
  cx: float
  cy: float
  width: int
  height: int

  @classmethod
  def from_fovy(cls, fovy_deg: float, width: int, height: int) -> "Intrinsics":
    """Square pixels, principal point at the centre (MuJoCo's camera model)."""
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
    return cls(f, f, width / 2, height / 2, width, height)


@dataclass(frozen=True)
class HandleEstimate:
  position: np.ndarray  # (3,) m, base frame
  normal: np.ndarray    # (3,) unit, the fitted plane's normal, pointing at the camera
  vertical: np.ndarray  # (3,) unit, the plane's axis closest to the base's +z
  points: int
  inliers: int


def backproject(depth: np.ndarray, mask: np.ndarray, k: Intrinsics) -> np.ndarray:
  """Camera-frame points (N, 3) of the masked pixels with finite, positive depth."""
  if depth.shape != mask.shape or depth.shape != (k.height, k.width):
    raise ValueError(f"depth {depth.shape} and mask {mask.shape} must be {(k.height, k.width)}")
  rows, cols = np.nonzero(mask & np.isfinite(depth) & (depth > 0))
  z = depth[rows, cols]
  x = (cols + 0.5 - k.cx) * z / k.fx
  y = -(rows + 0.5 - k.cy) * z / k.fy
  return np.stack([x, y, -z], axis=1)


def fit_plane_ransac(points: np.ndarray, threshold: float = 0.006, iterations: int = 200,
                     rng: np.random.Generator | None = None):
  """Plane through the most points within ``threshold`` (m): (unit normal, offset, inlier
  mask), refined by least squares on the inliers. Seedable through ``rng``."""
  rng = rng or np.random.default_rng(0)
  n = len(points)
  best = None
  for _ in range(iterations):
    a, b, c = points[rng.choice(n, 3, replace=False)]
    normal = np.cross(b - a, c - a)
    norm = np.linalg.norm(normal)
    if norm < 1e-9:
      continue
    normal /= norm
    inliers = np.abs((points - a) @ normal) < threshold
    if best is None or inliers.sum() > best.sum():
      best = inliers
  if best is None:
    raise NoHandle("degenerate point cloud: no plane")
  centroid = points[best].mean(0)
  _, _, vt = np.linalg.svd(points[best] - centroid, full_matrices=False)
  normal = vt[-1]
  return normal, -normal @ centroid, best


def estimate(depth: np.ndarray, mask: np.ndarray, k: Intrinsics, base_from_cam: np.ndarray,
             rng: np.random.Generator | None = None) -> HandleEstimate:
  """Handle pose in the base frame; raises ``NoHandle`` for too few valid masked pixels."""
  depth = np.asarray(depth, np.float64)
  mask = np.asarray(mask, bool)
  pts = backproject(depth, mask, k)
  if len(pts) < MIN_POINTS:
    raise NoHandle(f"only {len(pts)} masked pixels with valid depth (need {MIN_POINTS})")
  ring = backproject(depth, dilate(mask, RING_PIXELS) & ~mask, k)
  if len(ring) < MIN_POINTS:
    raise NoHandle("no surface around the handle to fit its mounting plane")
  normal, _, inliers = fit_plane_ransac(ring, rng=rng)
  if normal @ (-ring[inliers].mean(0)) < 0:  # face the camera
    normal = -normal
  rot, trans = base_from_cam[:3, :3], base_from_cam[:3, 3]
  position = rot @ pts.mean(0) + trans
  normal_b = rot @ normal
  up = np.array([0.0, 0.0, 1.0])
  vertical = up - (up @ normal_b) * normal_b
  if np.linalg.norm(vertical) < 1e-6:
    raise NoHandle("the fitted plane is horizontal: not a handle face")
  return HandleEstimate(position=position, normal=normal_b,
                        vertical=vertical / np.linalg.norm(vertical), points=len(pts),
                        inliers=int(inliers.sum()))


def depth_noise(depth: np.ndarray, rng: np.random.Generator, coefficient: float = 0.0015):
  """Stereo RGB-D depth noise: σ = coefficient·z² (≈ 1.5 mm at 1 m, 9 mm at 2.5 m)."""
  return depth + rng.normal(size=depth.shape) * coefficient * depth ** 2
