"""Observation and action layout of the ST4 policy: names, slices and physical scaling.

The one definition used by the MJX environment, the exporter and the onboard runtime.
"""
from __future__ import annotations

from mjxdoor import robot_spec as rs

# (name, size) in order; SPEC §4.
OBSERVATION_FIELDS: tuple[tuple[str, int], ...] = (
    ("joint_pos", rs.ARM_DOF),        # rad
    ("joint_vel", rs.ARM_DOF),        # rad/s
    ("joint_effort", rs.ARM_DOF),     # N·m, total motor torque incl. gravity compensation
    ("ee_pose", 6),                   # grasp point in the base frame: x, y, z (m), roll, pitch, yaw (rad)
    ("lidar", rs.LIDAR_SECTORS),      # m, closest return per 9° sector, right (−90°) to left
    ("base_pose", 3),                 # x, y (m), yaw (rad) in the door frame
    ("base_vel", 3),                  # vx, vy (m/s) in the door frame, yaw rate (rad/s)
)


def _slices():
  out, start = {}, 0
  for name, size in OBSERVATION_FIELDS:
    out[name] = slice(start, start + size)
    start += size
  return out, start


OBS_SLICES, OBS_SIZE = _slices()
assert OBS_SIZE == 53

DOOR_SIGNS_FIELD = "door_signs"
"""Optional last two inputs: the door's ψx, ψy ∈ {−1, +1} (SPEC §1), known once ST3 has
found the opening type. A policy trained with ``env.observe_door_signs`` takes them
(``OBS_SIZE + 2`` inputs, recorded in its file); the default policy infers the type."""
OBS_SIZE_WITH_SIGNS = OBS_SIZE + 2


def observation_size(door_signs: bool) -> int:
  """Inputs of a policy that is (or is not) told the door signs."""
  return OBS_SIZE_WITH_SIGNS if door_signs else OBS_SIZE

ACTION_FIELDS: tuple[tuple[str, int], ...] = (("joint_vel", rs.ARM_DOF), ("base_v", 1),
                                              ("base_omega", 1))
ACTION_SIZE = 9
# Multiply an action in [−1, 1] by this to get physical units: rad/s for the joints, m/s and
# rad/s for the base.
ACTION_SCALE: tuple[float, ...] = tuple(j.max_velocity for j in rs.GEN3_JOINTS) + (
    rs.BASE_MAX_V, rs.BASE_MAX_OMEGA)
