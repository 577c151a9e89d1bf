"""Observation and action layout of the ST4 policy: names, slices and physical scaling.

The one definition used by the MJX environment, the exporter and the onboard runtime.
"""
from __future__ import annotations

from typing import Any, Mapping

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

WRENCH_FIELD = "wrist_wrench"
"""Optional inputs after the 53 readings: the external wrench on the hand as the wrist's F/T
sensor gives it — force (N) then torque (N·m) about the grasp point, in the base frame
(``apf.readings.hand_state(r).wrench`` on the robot). A policy trained under the force and
torque stops (``env.observation.wrench``) then sees what it is stopped for; the joint efforts
carry it only mixed with gravity and the arm's own dynamics."""
WRENCH_SIZE = 6
WRENCH_TYPICAL_SCALE = (25.0, 25.0, 25.0, 5.0, 5.0, 5.0)
"""N, N·m: the spread a run's observation normaliser assumes for these inputs when it is
warm-started from a run without them (the wrist guard's soft limits), until it has seen
its own."""

DOOR_SIGNS_FIELD = "door_signs"
"""Optional last two inputs: the door's ψx, ψy ∈ {−1, +1} (SPEC §1), known once ST3 has
found the opening type. A policy trained with ``env.observation.door_signs`` takes them
(recorded in its file); the default policy infers the type."""
DOOR_SIGNS_SIZE = 2
OBS_SIZE_WITH_SIGNS = OBS_SIZE + DOOR_SIGNS_SIZE
EXTRA_FIELDS: tuple[tuple[str, int], ...] = ((WRENCH_FIELD, WRENCH_SIZE),
                                             (DOOR_SIGNS_FIELD, DOOR_SIGNS_SIZE))
"""The optional inputs, in their order after the 53 readings."""


def in_order(parts: Mapping[str, Any]) -> list:
  """The arrays of ``parts`` (by field name) in the inputs' one order: ``OBSERVATION_FIELDS``,
  then ``EXTRA_FIELDS``. Every builder of an observation (numpy or jax) joins its parts by it."""
  order = [name for name, _ in (*OBSERVATION_FIELDS, *EXTRA_FIELDS)]
  unknown = sorted(set(parts) - set(order))
  if unknown:
    raise ValueError(f"no observation field {unknown}; the fields are {order}")
  return [parts[name] for name in order if name in parts]


def observation_fields(door_signs: bool, wrench: bool = False) -> list[tuple[str, int, int]]:
  """(name, start, stop) of every input of a policy told the door signs and/or the wrench:
  the 53 readings, then the wrench, then the signs."""
  fields = [(name, sl.start, sl.stop) for name, sl in OBS_SLICES.items()]
  told = {WRENCH_FIELD: wrench, DOOR_SIGNS_FIELD: door_signs}
  extras = [(name, size) for name, size in EXTRA_FIELDS if told[name]]
  start = OBS_SIZE
  for name, size in extras:
    fields.append((name, start, start + size))
    start += size
  return fields


def observation_size(door_signs: bool, wrench: bool = False) -> int:
  """Inputs of a policy that is (or is not) told the door signs and the wrist wrench."""
  return OBS_SIZE + WRENCH_SIZE * wrench + DOOR_SIGNS_SIZE * door_signs

ACTION_FIELDS: tuple[tuple[str, int], ...] = (("joint_vel", rs.ARM_DOF), ("base_v", 1),
                                              ("base_omega", 1))
ACTION_SIZE = 9
# Multiply an action in [−1, 1] by this to get physical units: rad/s for the joints, m/s and
# rad/s for the base.
ACTION_SCALE: tuple[float, ...] = tuple(j.max_velocity for j in rs.GEN3_JOINTS) + (
    rs.BASE_MAX_V, rs.BASE_MAX_OMEGA)

JOINT_ACTIONS, HAND_ACTIONS = "joint", "hand"
ACTION_SPACES = (JOINT_ACTIONS, HAND_ACTIONS)
"""What a policy's 9 actions command. ``joint`` (SPEC §4): the 7 joint velocities, then the
base. ``hand`` (``mjxdoor.onboard.hand_action``): the hand's twist in the door frame, the
elbow's null-space motion, then the base; the arm's joint velocities come from the IK."""
HAND_ACTION_FIELDS: tuple[tuple[str, int], ...] = (
    ("hand_linear", 3), ("hand_angular", 3), ("elbow", 1), ("base_v", 1), ("base_omega", 1))
HAND_ACTION_SCALE: tuple[float, ...] = (
    (rs.HAND_MAX_V,) * 3 + (rs.HAND_MAX_OMEGA,) * 3
    + (rs.GEN3_JOINTS[rs.ELBOW_JOINT].max_velocity, rs.BASE_MAX_V, rs.BASE_MAX_OMEGA))


def action_fields(space: str = JOINT_ACTIONS) -> tuple[tuple[str, int], ...]:
  """(name, size) of the 9 actions of a policy of action ``space``."""
  return {JOINT_ACTIONS: ACTION_FIELDS, HAND_ACTIONS: HAND_ACTION_FIELDS}[space]


def action_scale(space: str = JOINT_ACTIONS) -> tuple[float, ...]:
  """Physical units per unit of action at full speed, for action ``space``."""
  return {JOINT_ACTIONS: ACTION_SCALE, HAND_ACTIONS: HAND_ACTION_SCALE}[space]
