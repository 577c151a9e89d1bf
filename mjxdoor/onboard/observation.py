"""From raw robot readings to the 53 observation numbers — numpy only.

The same definition as the MJX environment's ``_observation`` (shared helpers in
``lidar`` and ``spatial``; ``tests/test_onboard.py`` proves equality on the same states).
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard import layout, lidar, spatial


def build_observation(*, joint_pos, joint_vel, joint_effort, ee_pos_base, ee_rot_base,
                      lidar_ranges, lidar_angles, base_pose_door, base_vel_door) -> np.ndarray:
  """The observation of ``layout.OBSERVATION_FIELDS``.

  joint_pos/vel/effort: (7,) rad, rad/s, N·m (motor torque, gravity compensation included);
  ee_pos_base (3,) m and ee_rot_base (3, 3): the grasp point's frame in the base frame;
  lidar_ranges, lidar_angles: a scan of any number of beams (m; rad in the base frame,
  counter-clockwise from ahead; no-return beams as inf); base_pose_door (x, y, yaw) and
  base_vel_door (vx, vy, ω) relative to the door frame. Raises ``ValueError`` on a wrong
  shape or a non-finite reading (no-return LiDAR beams excepted), naming it.
  """
  parts = {
      "joint_pos": np.asarray(joint_pos, np.float64),
      "joint_vel": np.asarray(joint_vel, np.float64),
      "joint_effort": np.asarray(joint_effort, np.float64),
      "base_pose": np.asarray(base_pose_door, np.float64),
      "base_vel": np.asarray(base_vel_door, np.float64),
  }
  ee_pos = np.asarray(ee_pos_base, np.float64)
  ee_rot = np.asarray(ee_rot_base, np.float64)
  ranges = np.asarray(lidar_ranges, np.float64)
  angles = np.asarray(lidar_angles, np.float64)
  expected = {name: size for name, size in layout.OBSERVATION_FIELDS if name in parts}
  for name, n in expected.items():
    if parts[name].shape != (n,):
      raise ValueError(f"{name} must have shape ({n},), got {parts[name].shape}")
  if ee_pos.shape != (3,) or ee_rot.shape != (3, 3):
    raise ValueError("ee_pos_base must be (3,) and ee_rot_base (3, 3)")
  if ranges.ndim != 1 or ranges.shape != angles.shape or ranges.size == 0:
    raise ValueError("lidar_ranges and lidar_angles must be equal-length 1-D arrays")
  for name, value in [*parts.items(), ("ee_pos_base", ee_pos), ("ee_rot_base", ee_rot),
                      ("lidar_angles", angles)]:
    if not np.all(np.isfinite(value)):
      raise ValueError(f"non-finite reading in {name}: {value}")
  if np.any(np.isnan(ranges)) or np.any(ranges < 0):
    raise ValueError("lidar_ranges holds NaN or negative ranges")
  base_pose = parts["base_pose"].copy()
  base_pose[2] = spatial.wrap_angle(base_pose[2])
  sectors = lidar.sector_min(np.where(np.isinf(ranges), rs.LIDAR_MAX_RANGE, ranges), angles)
  obs = np.concatenate(layout.in_order({
      **parts, "ee_pose": np.concatenate([ee_pos, spatial.mat_to_rpy(ee_rot)]),
      "lidar": np.clip(sectors, 0.0, rs.LIDAR_MAX_RANGE), "base_pose": base_pose}))
  assert obs.shape == (layout.OBS_SIZE,)
  return obs
