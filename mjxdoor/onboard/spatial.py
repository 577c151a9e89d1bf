"""Rigid-body helpers on arrays, written once for numpy and jax.numpy.

Every function takes ``xp`` (``numpy`` by default, or ``jax.numpy``), so the MJX environment
and the numpy onboard runtime share one definition. Quaternions are (w, x, y, z).
"""
from __future__ import annotations

import numpy as np


def quat_mul(a, b, xp=np):
  aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
  bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
  return xp.stack([
      aw * bw - ax * bx - ay * by - az * bz,
      aw * bx + ax * bw + ay * bz - az * by,
      aw * by - ax * bz + ay * bw + az * bx,
      aw * bz + ax * by - ay * bx + az * bw,
  ], axis=-1)


def quat_conj(q, xp=np):
  return q * xp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def mat_to_rpy(mat, xp=np):
  """Roll, pitch, yaw (rad) of a rotation matrix (..., 3, 3), R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
  roll = xp.arctan2(mat[..., 2, 1], mat[..., 2, 2])
  pitch = xp.arcsin(xp.clip(-mat[..., 2, 0], -1.0, 1.0))
  yaw = xp.arctan2(mat[..., 1, 0], mat[..., 0, 0])
  return xp.stack([roll, pitch, yaw], axis=-1)


def yaw_rotation(yaw, xp=np):
  """2x2 rotation matrices for planar angles (...,) -> (..., 2, 2)."""
  c, s = xp.cos(yaw), xp.sin(yaw)
  return xp.stack([xp.stack([c, -s], -1), xp.stack([s, c], -1)], -2)


def wrap_angle(a, xp=np):
  return (a + np.pi) % (2 * np.pi) - np.pi


def weld_relpose(pos1, mat1, quat1, pos2, mat2, quat2, anchor, xp=np):
  """MuJoCo weld ``eq_data[3:10]`` that holds body2 exactly where it is relative to body1.

  MuJoCo's weld keeps ``pos1 + R1·relpos == pos2 + R2·anchor`` and ``q1·relquat == q2``.
  """
  relpos = xp.swapaxes(mat1, -1, -2) @ (pos2 + mat2 @ anchor - pos1)
  relquat = quat_mul(quat_conj(quat1, xp), quat2, xp)
  return xp.concatenate([relpos, relquat], axis=-1)
