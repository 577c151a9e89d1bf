"""Forward kinematics and the geometric Jacobian of the Gen3 arm in the base frame — numpy only.

The chain is rebuilt from ``robot_spec`` (the figures the MJCF is written from), so the robot
computer needs no simulator: base → arm mount → 7 joints (each a fixed offset and roll, then a
turn about local +z) → tool flange (the F/T sensor frame) → the ``ee`` grasp point
(x = approach, z = up at the home posture). ``tests/test_apf_ik.py`` pins it against MuJoCo.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor import robot_spec as rs


def _rot_x(a: float) -> np.ndarray:
  c, s = np.cos(a), np.sin(a)
  return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _quat_to_mat(q) -> np.ndarray:
  w, x, y, z = q
  return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                   [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                   [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _transform(rot, pos) -> np.ndarray:
  t = np.eye(4)
  t[:3, :3], t[:3, 3] = rot, pos
  return t


# Fixed parent → joint-frame transforms, the flange and the grasp point: built once.
_MOUNT = _transform(np.eye(3), rs.ARM_MOUNT_XYZ)
_JOINT_OFFSETS = tuple(_transform(_rot_x(j.parent_to_child_roll), j.parent_to_child_xyz)
                       for j in rs.GEN3_JOINTS)
_FLANGE = _transform(_rot_x(rs.TOOL_ROLL), (0.0, 0.0, rs.TOOL_OFFSET_Z))
_EE = _transform(_quat_to_mat(rs.EE_FROM_TOOL_QUAT), (0.0, 0.0, rs.GRASP_DEPTH))

LOWER = np.array([-j.limit if j.limit is not None else -np.inf for j in rs.GEN3_JOINTS])
UPPER = -LOWER
MAX_VELOCITY = np.array([j.max_velocity for j in rs.GEN3_JOINTS])
CONTINUOUS = ~np.isfinite(LOWER)


def joint_error(target, q) -> np.ndarray:
  """``target − q`` (7,) rad, the short way round for continuous joints only: a limited joint
  must go back the way it came, never through its stop."""
  err = np.asarray(target, float) - np.asarray(q, float)
  return np.where(CONTINUOUS, (err + np.pi) % (2 * np.pi) - np.pi, err)


@dataclass(frozen=True)
class ArmFrames:
  """Kinematics of one posture, all in the base frame."""

  ee_pos: np.ndarray      # (3,) m, the grasp point
  ee_rot: np.ndarray      # (3, 3), columns = ee axes
  sensor_rot: np.ndarray  # (3, 3), the F/T sensor (tool flange) axes
  sensor_pos: np.ndarray  # (3,) m, the F/T sensor's origin
  jacobian: np.ndarray    # (6, 7): [linear velocity of ee_pos; angular velocity] per rad/s
  arm_base: np.ndarray    # (3,) m, where joint 1 sits (centre of the reach band)


def forward(q) -> ArmFrames:
  """Frames and Jacobian of the arm posture ``q`` (7,) rad."""
  t = _MOUNT
  axes, origins = [], []
  for offset, qi in zip(_JOINT_OFFSETS, q):
    t = t @ offset
    axes.append(t[:3, 2].copy())
    origins.append(t[:3, 3].copy())
    c, s = np.cos(qi), np.sin(qi)
    t = t.copy()
    t[:3, :2] = t[:3, :2] @ np.array([[c, -s], [s, c]])
  flange = t @ _FLANGE
  ee = flange @ _EE
  p = ee[:3, 3]
  z = np.array(axes)
  jac = np.vstack([np.cross(z, p - np.array(origins)).T, z.T])
  return ArmFrames(ee_pos=p.copy(), ee_rot=ee[:3, :3].copy(), sensor_rot=flange[:3, :3].copy(),
                   sensor_pos=flange[:3, 3].copy(),
                   jacobian=jac, arm_base=origins[0])


def _home_reach() -> float:
  """How far from the base's axle (m, horizontally) the gripper reaches at q_init: its
  fingertips, a finger's half width to the side."""
  f = forward(np.array(rs.HOME_QPOS))
  tip = f.sensor_pos[:2] + rs.GRIPPER_LENGTH * f.ee_rot[:2, 0]
  return float(np.hypot(np.linalg.norm(tip), rs.GRIPPER_HALF_WIDTH))


HOME_REACH = _home_reach()
"""The radius the folded arm sweeps when the base turns in place (0.72 m, beyond the base's
own front corners at 0.39 m)."""
