"""What the robot's drivers do to every velocity command before the motors see it.

The Gen3's joint velocity control and the base's wheel controller clip a command to their
velocity limits and ramp towards it at their acceleration limits, every servo tick. The MJX
environment and the simulated robot both pass commands through ``ramp`` at each physics
step, so a policy meets the same limits in training as on the robot. Pure arithmetic on
numpy or jax.numpy (``xp``).
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs

ARM_MAX_VELOCITY = np.array([j.max_velocity for j in rs.GEN3_JOINTS])
ARM_MAX_ACCELERATION = np.array(rs.ARM_MAX_ACCELERATION)
BASE_MAX_VELOCITY = np.array([rs.BASE_MAX_V, rs.BASE_MAX_OMEGA])
BASE_MAX_ACCELERATION = np.array([rs.BASE_MAX_ACC, rs.BASE_MAX_ALPHA])
MAX_VELOCITY = np.concatenate([ARM_MAX_VELOCITY, BASE_MAX_VELOCITY])
"""Limits of the 9 commanded speeds: 7 joints (rad/s), base v (m/s) and ω (rad/s)."""
MAX_ACCELERATION = np.concatenate([ARM_MAX_ACCELERATION, BASE_MAX_ACCELERATION])


def clip_to_limits(command, xp=np):
  """A (9,) command — joint velocities, then base (v, ω) — within the velocity limits."""
  limit = xp.asarray(MAX_VELOCITY)
  return xp.clip(command, -limit, limit)


def ramp(current, target, dt: float, xp=np):
  """The (9,) command the drivers hold for the next ``dt`` seconds: ``current`` moved towards
  ``target`` (both within the velocity limits) by at most the acceleration limits × ``dt``."""
  step = xp.asarray(MAX_ACCELERATION) * dt
  return current + xp.clip(target - current, -step, step)
