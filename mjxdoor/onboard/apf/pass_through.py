"""After the door is open: the base moves in while the hand holds the door, the gripper lets
go, the hand backs off the handle, the arm returns to q_init; then autonomous driving (here:
along the doorway's centre line until ``pass_distance`` past the wall)."""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf import arm_model, base_planner
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state, to_base
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, hand_to, joint_move

Q_INIT = np.array(rs.HOME_QPOS)
HOME = arm_model.forward(Q_INIT)
GRIPPER_OPEN = 0.09
RETREAT = 0.12
"""The hand backs off the released handle this far along its approach axis (m)."""
ADVANCE_TIME = 6.0
"""Longest the base moves in while holding the door (s)."""
ADVANCE_SPEED = 0.1
"""Base speed while it moves in holding the door (m/s): at full speed, and turning onto the
centre line, the hand held 0.9 m ahead is swept faster than the arm can take back, and a
rigid bar grasp passed 100 N within 0.2 s (1.5 m doors)."""
CLEAR_TIME = 4.0
"""Longest the hand may take back to its q_init position (s), in a straight line first: a
joint-space move from beside the leaf could sweep the arm through it."""
HOME_TIME = 20.0
"""Longest the arm may take back to q_init (s)."""


class PassThrough:
  def __init__(self, cfg: APFConfig, r: Readings, retreat_door=None):
    """``retreat_door``: for a hand that holds nothing (it pushed the leaf), the door-frame
    direction (3,) to back off in; it skips moving in and letting go."""
    self.cfg = cfg
    self.pi = ForcePI(*cfg.feedback_gains, cfg.integral_limit)
    h = hand_state(r)
    self.hold_pos, self.hold_rot = h.pos_door.copy(), h.rot_door.copy()
    self.phase, self.t = "advance", 0.0
    self.retreat_door = None if retreat_door is None else np.asarray(retreat_door, float)
    if self.retreat_door is not None:
      self.phase = "retreat"

  def _next(self, phase: str):
    self.phase, self.t = phase, 0.0
    self.pi.reset()

  def __call__(self, r: Readings) -> Step:
    cfg = self.cfg
    h = hand_state(r)
    self.t += cfg.control_dt
    pose = r.base_pose
    if self.phase in ("advance", "release", "retreat"):
      # The hand keeps the door where it is (door frame), whatever the base does.
      target = to_base(self.hold_pos - np.r_[pose[:2], 0.0], pose[2])
      rot = _door_to_base_rot(self.hold_rot, pose[2])
      base = (0.0, 0.0)
      if self.phase == "advance":
        # As far in as the arm's reach band allows, on the centre line.
        goal_x = self.hold_pos[0] - h.frames.arm_base[0] - cfg.reach_min
        base = base_planner.drive_to(pose, (goal_x, 0.0), cfg, max_v=ADVANCE_SPEED,
                                     max_omega=cfg.hold_max_omega)
        if abs(goal_x - pose[0]) < 0.03 or self.t > ADVANCE_TIME:
          self._next("release")
      elif self.phase == "release":
        if self.t > 3 * cfg.control_dt:
          self._next("retreat")
        cmd = hand_to(h, r, target, rot, cfg, self.pi)
        return Step(cmd, gripper=GRIPPER_OPEN)
      else:
        away = (rot[:, 0] if self.retreat_door is None
                else -to_base(self.retreat_door, pose[2]))
        target = target - RETREAT * min(self.t / 1.5, 1.0) * away
        if self.t > 1.6:
          self._next("clear")
      return Step(hand_to(h, r, target, rot, cfg, self.pi, base=base))
    if self.phase == "clear":
      cmd = hand_to(h, r, HOME.ee_pos, HOME.ee_rot, cfg, self.pi)
      if np.linalg.norm(HOME.ee_pos - h.frames.ee_pos) < 0.03 or self.t > CLEAR_TIME:
        self._next("home")
      return Step(cmd)
    if self.phase == "home":
      cmd, err = joint_move(r, Q_INIT, cfg)
      if err < cfg.home_tolerance:
        return Step(cmd, DONE, "arm at q_init")
      if self.t > HOME_TIME:
        return Step(cmd, FAILED, f"arm did not reach q_init (error {err:.2f} rad)")
      return Step(cmd)
    raise AssertionError(self.phase)


def _door_to_base_rot(rot_door: np.ndarray, base_yaw: float) -> np.ndarray:
  c, s = np.cos(base_yaw), np.sin(base_yaw)
  return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot_door


class Drive:
  """Autonomous driving, reduced to what this task needs: on through the doorway."""

  def __init__(self, cfg: APFConfig):
    self.cfg, self.t = cfg, 0.0

  def __call__(self, r: Readings) -> Step:
    cfg = self.cfg
    self.t += cfg.control_dt
    base = base_planner.drive_to(r.base_pose, (cfg.pass_distance + 0.2, 0.0), cfg)
    cmd, _ = joint_move(r, Q_INIT, cfg, base=base)
    if r.base_pose[0] >= cfg.pass_distance:
      return Step(cmd, DONE, f"through the doorway: base at x = {r.base_pose[0]:.2f} m")
    if self.t > 30.0:
      return Step(cmd, FAILED, "did not get through the doorway in 30 s")
    return Step(cmd)
