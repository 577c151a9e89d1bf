"""APF ST4 on the simulated robot, from the RL environment's start (grasped, unlatched).

``run_st4_apf`` is the APF twin of ``run_policy.run_episode``: the same start
(``SimRobot.st4``), the same 0.2 s period, the same judgement (clear width ≥ the robot's
width, no collision and no stop by the safety monitor; at a door angle of π/2 the commands
end and the robot holds the door ``hold_time`` more) and the same interaction metrics, so grid
benchmarks can put the two controllers side by side.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import door_model
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import OpeningType
from mjxdoor.onboard.apf import readings as rd
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.opener import DoorOpener
from mjxdoor.sim.metrics import EpisodeResult, InteractionLog
from mjxdoor.sim.robot import SimRobot


def run_st4_apf(width: float, yaw: float, opening: str = "push_ccw", handle: str = "lever",
                seed: int = 0, steps: int = 100, video=None,
                cfg: APFConfig = APFConfig(),
                door: door_model.DoorDynamics = door_model.FIXED,
                hold_time: float = rs.HOLD_TIME) -> EpisodeResult:
  """One APF ST4 episode on ``door``; ψx, ψy are the opening type's (ST3's job is done at
  this start). A collision anywhere, or the safety monitor's stop, fails it."""
  kind = OpeningType.parse(opening)
  robot = SimRobot.st4(width, yaw, kind, handle, seed=seed, control_dt=cfg.control_dt,
                       door=door)
  opener = DoorOpener(cfg, kind.psi_x, kind.psi_y, handle)
  opener.begin(rd.Readings.from_robot(robot))
  log = InteractionLog(robot, video)
  opened_at = None
  stopped = ""
  n = hold = 0
  hold_steps = rs.hold_periods(hold_time, robot.control_dt)
  for n in range(1, steps + 1):
    r = rd.Readings.from_robot(robot)
    stopped = rd.fault(r, cfg) or ""
    if stopped:
      robot.command(np.zeros(rs.ARM_DOF), 0.0, 0.0)
      break
    if hold:  # the open door held: the drivers ramp the robot to rest
      robot.command(np.zeros(rs.ARM_DOF), 0.0, 0.0)
    else:
      cmd = opener(r)
      robot.command(cmd.joint_velocity, cmd.v, cmd.omega)
    robot.step()
    log.record()
    angle = robot.door_angle()
    if opened_at is None and not robot.collided and rs.clear_width(width, angle) >= rs.ROBOT_WIDTH:
      opened_at = n * robot.control_dt
    if robot.collided:
      break
    if hold or angle >= np.pi / 2:
      hold += 1
      if hold > hold_steps:
        break
  stopped = stopped or rd.fault(rd.Readings.from_robot(robot), cfg) or ""
  return log.result(success=opened_at is not None and not stopped and not robot.collided,
                    time_to_open_s=opened_at, steps=n, stopped=stopped)
