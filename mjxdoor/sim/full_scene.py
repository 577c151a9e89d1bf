"""The full-sequence scene: the robot about 2.5 m in front of a closed, latched door.

The base's lateral offset (from the doorway's centre line) and yaw are drawn from ``seed``;
the latch and the grasp are simulated mechanisms (``SimRobot(mechanisms=True)``), the hand can
touch the grip and the leaf, and a bar handle has no latch.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import door_model, scene
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.sim.robot import SimRobot

START_DISTANCE = 2.5
"""Base origin to the wall plane at the start (m)."""
LATERAL_RANGE = 0.25
"""Start offset from the doorway's centre line, drawn in ±this (m)."""
YAW_RANGE = 0.25
"""Start yaw, drawn in ±this (rad): the handle stays inside the wrist camera's view."""


def start_pose(seed: int) -> tuple[float, float, float]:
  rng = np.random.default_rng(seed)
  return (-START_DISTANCE, float(rng.uniform(-LATERAL_RANGE, LATERAL_RANGE)),
          float(rng.uniform(-YAW_RANGE, YAW_RANGE)))


def make_robot(opening: str, handle: str, width: float, seed: int = 0,
               door: door_model.DoorDynamics = door_model.FIXED, yaw: float | None = None,
               **kw) -> SimRobot:
  """A ``SimRobot`` at the start of the whole task (ST1) in front of ``door``; ``yaw``
  replaces the start yaw drawn from ``seed``."""
  handle_type = HandleType.parse(handle)
  pose = start_pose(seed)
  if yaw is not None:
    pose = (pose[0], pose[1], float(yaw))
  cfg = scene.SceneConfig(width=width, opening=OpeningType.parse(opening), handle=handle_type,
                          base_pose=pose, latched=handle_type is not HandleType.BAR,
                          grasped=False, finger_joints=True, hand_contacts=True, door=door)
  return SimRobot(cfg, seed=seed, mechanisms=True, **kw)
