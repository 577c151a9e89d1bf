"""One control period's sensor readings, and the checks that stand between them and motion.

A reading that is not finite, or a wrist reading at the sensor's end of range, is a sensor
fault: the controller must not act on it (a saturated sensor hides how hard the hand really
pushes). A finite reading beyond the hard force/torque limit stops the robot too.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor.onboard.apf import arm_model
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import external_wrench


@dataclass(frozen=True)
class Readings:
  q: np.ndarray          # (7,) joint positions (rad)
  qd: np.ndarray         # (7,) joint velocities (rad/s)
  effort: np.ndarray     # (7,) joint torques (N·m)
  force: np.ndarray      # (3,) wrist force the hand exerts, sensor frame (N)
  torque: np.ndarray     # (3,) wrist torque, sensor frame (N·m)
  base_pose: np.ndarray  # (3,) x, y (m), yaw (rad) in the door frame
  base_vel: np.ndarray   # (3,) vx, vy (m/s), ω (rad/s) in the door frame
  peak_force: float = 0.0   # largest |force| (N) of the sensor's stream since the last period
  peak_torque: float = 0.0  # largest |torque| (N·m) of it; 0 where the interface gives none

  @classmethod
  def from_robot(cls, robot) -> "Readings":
    """From any robot interface with ``joint_states``, ``wrist_wrench`` and ``odometry``
    (and ``wrist_peaks``, the sensor stream's peaks between readings, where it has one)."""
    q, qd, effort = robot.joint_states()
    force, torque = robot.wrist_wrench()
    pose, vel = robot.odometry()
    peaks = robot.wrist_peaks() if hasattr(robot, "wrist_peaks") else (0.0, 0.0)
    return cls(*(np.asarray(a, float) for a in (q, qd, effort, force, torque, pose, vel)),
               *(float(p) for p in peaks))


def fault(r: Readings, cfg: APFConfig) -> str | None:
  """Why these readings must not drive the robot, or None when they may."""
  for name in ("q", "qd", "effort", "force", "torque", "base_pose", "base_vel"):
    if not np.all(np.isfinite(getattr(r, name))):
      return f"sensor fault: non-finite {name}"
  if np.any(np.abs(r.force) >= cfg.safety.sensor_force_range) or np.any(
      np.abs(r.torque) >= cfg.safety.sensor_torque_range):
    return "sensor fault: wrist force/torque reading saturated"
  # The monitor watches the sensor's stream, not only this period's reading.
  force = max(float(np.linalg.norm(r.force)), r.peak_force)
  torque = max(float(np.linalg.norm(r.torque)), r.peak_torque)
  if force > cfg.safety.hard_force_limit:
    return f"hard force limit: {force:.1f} N > {cfg.safety.hard_force_limit} N"
  if torque > cfg.safety.hard_torque_limit:
    return f"hard torque limit: {torque:.1f} N·m > {cfg.safety.hard_torque_limit} N·m"
  return None


@dataclass(frozen=True)
class HandState:
  """The hand as the controller needs it, derived from one ``Readings``."""

  frames: arm_model.ArmFrames
  pos_door: np.ndarray   # (3,) grasp point in the door frame (m)
  rot_door: np.ndarray   # (3, 3) hand axes in the door frame
  yaw_door: float        # heading of the hand's approach axis in the door frame (rad)
  wrench: np.ndarray     # (6,) what the world applies to the hand, base frame, at the grasp point


def hand_state(r: Readings) -> HandState:
  frames = arm_model.forward(r.q)
  x, y, yaw = r.base_pose
  c, s = np.cos(yaw), np.sin(yaw)
  rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
  pos = rz @ frames.ee_pos + np.array([x, y, 0.0])
  rot = rz @ frames.ee_rot
  wrench = external_wrench(r.force, r.torque, frames.sensor_rot, frames.ee_pos - frames.sensor_pos)
  return HandState(frames, pos, rot, float(np.arctan2(rot[1, 0], rot[0, 0])), wrench)


def to_base(vec_door: np.ndarray, base_yaw: float) -> np.ndarray:
  """A door-frame twist (6,) or vector (3,) expressed in the base frame."""
  c, s = np.cos(base_yaw), np.sin(base_yaw)
  rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
  vec = np.asarray(vec_door, float)
  if vec.shape == (3,):
    return rz_t @ vec
  return np.concatenate([rz_t @ vec[:3], rz_t @ vec[3:]])

