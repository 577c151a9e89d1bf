"""``mjxdoor run-policy``: an exported policy on the simulated robot at the 0.2 s period.

It uses only what a real robot would have: the robot interface's readings, the numpy
observation builder and the numpy policy. It reports success, time to open and the
interaction metrics of the paper's real-world comparison.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import door_model
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import OpeningType
from mjxdoor.onboard import Policy, build_observation
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.readings import Readings, fault, hand_state
from mjxdoor.onboard.apf.rl_guard import PolicyGuard
from mjxdoor.onboard.hand_action import policy_arm, sent_unguarded
from mjxdoor.onboard.apf.task import limit_acceleration
from mjxdoor.sim.metrics import EpisodeResult, InteractionLog
from mjxdoor.sim.robot import SimRobot

__all__ = ["EpisodeResult", "observe", "run_episode"]


def observe(robot: SimRobot) -> np.ndarray:
  q, qd, effort = robot.joint_states()
  ee_pos, ee_rot = robot.ee_pose_base()
  ranges, angles = robot.lidar_scan()
  pose, vel = robot.odometry()
  return build_observation(joint_pos=q, joint_vel=qd, joint_effort=effort, ee_pos_base=ee_pos,
                           ee_rot_base=ee_rot, lidar_ranges=ranges, lidar_angles=angles,
                           base_pose_door=pose, base_vel_door=vel)


def run_episode(policy: Policy, width: float, yaw: float, opening: str = "push_ccw",
                steps: int = 100, success_width: float = rs.ROBOT_WIDTH, seed: int = 0,
                open_angle: float = np.pi / 2, video=None, handle: str = "lever",
                collision_revokes_success: bool = True,
                door: door_model.DoorDynamics = door_model.FIXED,
                monitor: APFConfig | None = APFConfig(),
                hold_time: float = rs.HOLD_TIME) -> EpisodeResult:
  """One ST4 episode on ``door``; with ``video`` (a .gif or .mp4 path) also writes what it
  looked like. As in training: a collision fails the episode (``collision_revokes_success``
  False: only one before the door counts open), and so does the safety ``monitor`` stopping
  the robot at its hard wrist force or torque limit (None: no monitor, to study a policy
  trained before it); at ``open_angle`` the policy's commands end and the robot holds the
  door ``hold_time`` more, within ``steps`` (``DoorEnvConfig.episode.hold_time``). ``steps`` of the
  result: the periods the robot ran."""
  robot = SimRobot.st4(width, yaw, opening, handle, seed=seed, door=door)
  log = InteractionLog(robot, video)
  opened_at = None
  n = 0
  door = OpeningType.parse(opening)
  # A policy trained to hand pull doors over to APF was never asked to pull further: its
  # commands end there, as its training episodes' did.
  handover = policy.contract.pull_handover_angle if door.psi_x < 0 else 0.0
  # A policy trained behind the wrist guard runs behind it here too, as in the task.
  guard = PolicyGuard(APFConfig()) if policy.contract.wrist_guard else None
  sent = np.zeros(7)
  stopped = ""
  hold = 0  # periods since the open angle; the policy commands nothing then
  hold_steps = rs.hold_periods(hold_time, robot.control_dt)
  for n in range(1, steps + 1):
    stopped = (monitor is not None and fault(Readings.from_robot(robot), monitor)) or ""
    if stopped:  # the monitor stops the robot: the episode ends, a failure
      robot.command(np.zeros(7), 0.0, 0.0)
      n -= 1
      break
    if hold:  # the open door held: the drivers ramp the joints and the base to rest
      robot.command(np.zeros(7), 0.0, 0.0)
    else:
      told = ({"wrench": hand_state(Readings.from_robot(robot)).wrench}
              if policy.contract.observe_wrench else {})
      action = policy.to_physical(policy.act(observe(robot), (door.psi_x, door.psi_y), **told))
      r = Readings.from_robot(robot)
      arm = policy_arm(policy.contract.action_space, action, r.q, r.base_pose[2])
      v, omega = action[7], action[8]
      if guard is not None:
        qd, v, omega = guard(r, arm, v, omega)
        ramp = guard.cfg.guard.rl_guard_acceleration * robot.control_dt
        qd = sent = limit_acceleration(sent, qd, ramp)
      else:
        qd = sent_unguarded(arm, v, omega)
      robot.command(qd, v, omega)
    robot.step()
    log.record()
    angle = robot.door_angle()
    handed_over = 0 < handover <= angle
    if (opened_at is None and not robot.collided
        and (rs.clear_width(width, angle) >= success_width or handed_over)):
      opened_at = n * robot.control_dt
    if robot.collided:
      break
    if hold or angle >= open_angle or handed_over:
      hold += 1
      if hold > hold_steps:
        break
  if monitor is not None:
    stopped = stopped or fault(Readings.from_robot(robot), monitor) or ""
  return log.result(success=(opened_at is not None and not stopped
                             and not (collision_revokes_success and robot.collided)),
                    time_to_open_s=opened_at, steps=n, stopped=stopped)
