"""Force/torque feedback of the APF controller (SPEC §6) — numpy only.

Only the part of the wrench beyond its limit counts: σ_err = sign(σ)·max(|σ| − Ω, 0), per
axis. The counter velocity Ẋ_ff = K_p σ_err + K_i ∫σ_err dt moves the hand *with* the force
the world puts on it, so a door that pushes back is followed, not fought.
"""
from __future__ import annotations

import numpy as np


def excess(wrench: np.ndarray, limits: np.ndarray) -> np.ndarray:
  """σ_err: how far each axis of ``wrench`` lies beyond ±``limits`` (0 inside)."""
  return np.sign(wrench) * np.maximum(np.abs(wrench) - limits, 0.0)


def external_wrench(force_sensor, torque_sensor, sensor_rot, lever_arm) -> np.ndarray:
  """The wrench (6,) the world applies to the hand, in the base frame, about the grasp point.

  The sensor reports what the hand exerts on the world (σ_ee, τ_ee in its own frame), about
  its own origin; ``lever_arm`` (3,) is sensor origin → grasp point in the base frame.
  """
  f = -(sensor_rot @ np.asarray(force_sensor, float))
  tau = -(sensor_rot @ np.asarray(torque_sensor, float))
  # Moving the reference point from the sensor to the grasp point: τ_ee = τ_s − r × f.
  return np.concatenate([f, tau - np.cross(lever_arm, f)])


class ForcePI:
  """The PI counter velocity, with a bounded integral that drains where the wrench is within
  its limit (so a push long gone does not keep steering the hand)."""

  def __init__(self, kp: np.ndarray, ki: np.ndarray, integral_limit: float):
    self.kp, self.ki, self.integral_limit = kp, ki, integral_limit
    self.integral = np.zeros(6)

  def reset(self):
    self.integral[:] = 0.0

  def __call__(self, wrench_ext: np.ndarray, limits: np.ndarray, dt: float) -> np.ndarray:
    err = excess(wrench_ext, limits)
    self.integral = np.where(err != 0.0, self.integral + err * dt, 0.5 * self.integral)
    self.integral = np.clip(self.integral, -self.integral_limit, self.integral_limit)
    return self.kp * err + self.ki * self.integral
