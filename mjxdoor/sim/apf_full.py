"""The whole task (ST1–ST4, pass, drive) by the onboard APF pipeline on the simulated robot,
with ground truth to judge it: the handle's true pose, the opening type, collisions, the
clear width reached, where the robot ended up."""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjxdoor import door_model
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import OpeningType
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.task import TaskResult, run_task
from mjxdoor.sim import full_scene
from mjxdoor.sim.metrics import InteractionLog


@dataclasses.dataclass
class FullResult:
  opening: str
  handle: str
  width: float
  seed: int
  success: bool
  task: TaskResult
  collided: bool
  max_clear_width: float
  final_base_x: float
  true_grasp_door: np.ndarray
  true_normal_door: np.ndarray
  metrics: dict
  wall_s: float
  masks: str = "renderer"
  """Where ST1's handle mask came from (``segmentation.MASK_SOURCES``)."""
  door: door_model.DoorDynamics | None = None

  @property
  def opening_correct(self) -> bool:
    return self.task.opening == self.opening

  def grasp_error(self) -> float | None:
    if self.task.grasp_door is None:
      return None
    return float(np.linalg.norm(self.task.grasp_door - self.true_grasp_door))

  def normal_error_deg(self) -> float | None:
    if self.task.normal_door is None:
      return None
    c = np.clip(self.task.normal_door @ self.true_normal_door, -1, 1)
    return float(np.degrees(np.arccos(c)))


def run_full(opening: str = "push_ccw", handle: str = "lever", width: float = 1.0,
             seed: int = 0, cfg: APFConfig = APFConfig(), policy=None, video=None,
             max_time: float = 180.0, masks: str | None = None,
             segmentation_model=None, door: door_model.DoorDynamics = door_model.FIXED,
             yaw: float | None = None, on_step=None) -> FullResult:
  """Success = the task ends DONE (robot through the doorway, arm at q_init) with no collision
  and the clear width reached ≥ the robot's width. ST1's handle mask and class come from
  ``masks`` (``segmentation.with_masks``: by default the shipped network's, ``"renderer"``
  for the simulator's ground truth, ``"bbox"`` for the box baseline). ``door``: its
  dynamics; ``yaw``: the start yaw instead of the one drawn from ``seed``; ``on_step(robot,
  t)``: called after every period (``compare`` records the ST4 window with it)."""
  from mjxdoor.onboard import segmentation as seg
  start = time.perf_counter()
  robot = seg.with_masks(full_scene.make_robot(opening, handle, width, seed, door=door,
                                               yaw=yaw, control_dt=cfg.control_dt),
                         masks, segmentation_model)
  m, d = robot.m, robot.d
  true_grasp = d.site_xpos[m.site("grasp_target").id].copy()
  log = InteractionLog(robot, video)
  widest = [0.0]
  t = [0.0]

  def each_step():
    log.record()
    widest[0] = max(widest[0], rs.clear_width(width, robot.door_angle()))
    t[0] += cfg.control_dt
    if on_step:
      on_step(robot, t[0])

  task = run_task(robot, cfg, policy=policy, max_time=max_time, on_step=each_step, seed=seed)
  log.close()
  robot.close()
  success = task.passed and not robot.collided and widest[0] >= rs.ROBOT_WIDTH
  return FullResult(opening=OpeningType.parse(opening).value, handle=handle, width=width,
                    seed=seed, success=success, task=task, collided=robot.collided,
                    max_clear_width=widest[0], final_base_x=float(robot.odometry()[0][0]),
                    true_grasp_door=true_grasp, true_normal_door=np.array([-1.0, 0.0, 0.0]),
                    metrics=log.metrics(), wall_s=time.perf_counter() - start,
                    masks=getattr(robot, "source", "renderer"), door=door)
