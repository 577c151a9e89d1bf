"""Damped-least-squares velocity IK that respects joint position and velocity limits — numpy.

``q̇ = Jᵀ(JJᵀ + λ²I)⁻¹ Ẋ + (I − J⁺J) q̇_posture``. A joint that would cross its position limit
(less a margin) within one control period is pinned at the fastest velocity that stops it
there and the rest is re-solved without it, so the remaining joints still track the twist as
well as they can. Finally the whole q̇ is scaled down uniformly (not clipped joint by joint)
so no joint exceeds its velocity limit: scaling keeps the twist's direction, clipping would
bend it.
"""
from __future__ import annotations

import numpy as np

from mjxdoor.onboard.apf import arm_model


def _dls(jac: np.ndarray, twist: np.ndarray, damping: float) -> np.ndarray:
  """Damped pseudo-inverse times ``twist``."""
  return jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(jac.shape[0]), twist)


def solve(jac: np.ndarray, twist: np.ndarray, q: np.ndarray, dt: float, *, damping: float,
          limit_margin: float, velocity_scale: float = 1.0,
          posture_velocity: np.ndarray | None = None) -> np.ndarray:
  """Joint velocities (7,) rad/s that best give ``twist`` (6,) [m/s; rad/s] at posture ``q``.

  ``dt`` (s) is how long the command is held; ``limit_margin`` (rad) keeps joints that far
  inside their position limits; ``velocity_scale`` (0, 1] shrinks the velocity limits;
  ``posture_velocity`` (7,) rad/s is followed only in the twist's null space.
  """
  n = jac.shape[1]
  lo = arm_model.LOWER + limit_margin
  hi = arm_model.UPPER - limit_margin
  # The velocity each joint may have for one period without leaving [lo, hi].
  vmin, vmax = (lo - q) / dt, (hi - q) / dt
  free = np.ones(n, bool)
  qd = np.zeros(n)
  for _ in range(n):
    jf = jac[:, free]
    rest = twist - jac[:, ~free] @ qd[~free]
    qd_free = _dls(jf, rest, damping)
    if posture_velocity is not None:
      pinv = jf.T @ np.linalg.inv(jf @ jf.T + damping ** 2 * np.eye(jf.shape[0]))
      qd_free += (np.eye(jf.shape[1]) - pinv @ jf) @ posture_velocity[free]
    qd[free] = qd_free
    over = free & ((qd > vmax) | (qd < vmin))
    if not over.any():
      break
    qd[over] = np.clip(qd[over], vmin[over], vmax[over])
    free &= ~over
    if not free.any():
      break
  peak = np.max(np.abs(qd) / (arm_model.MAX_VELOCITY * velocity_scale))
  return qd / peak if peak > 1.0 else qd
