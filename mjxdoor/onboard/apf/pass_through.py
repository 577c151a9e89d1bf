"""After the door is open: the base moves in while the hand holds the door, the gripper lets
go, the hand backs off the handle, the arm returns to q_init; then autonomous driving (here:
along the doorway's line, ``base_planner.pass_line``, until ``passing.pass_distance`` past the
wall), lined up first (``staging``) where an RL ST4 left the base turned or off the line."""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard import lidar
from mjxdoor.onboard.apf import arm_model, base_planner
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.door_arc import DoorArc
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state, to_base
from mjxdoor.onboard.apf.staging import (Staging, lined_up, needs_squaring, needs_staging,
                                         short_of_doorway)
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, hand_to, joint_move, rot_z
from mjxdoor.onboard.spatial import wrap_angle

Q_INIT = np.array(rs.HOME_QPOS)
HOME = arm_model.forward(Q_INIT)
GRIPPER_OPEN = 0.09
RETREAT = 0.25
"""The hand backs off the released handle this far along its approach axis (m)..."""
RETREAT_TIME = 1.0
"""... in this long (s; 0.25 m/s, fed forward). The base stands still meanwhile, and a closer swings the
released leaf back: 1.5 s of it let a 1.25 m door's 15 N·m closer bring the leaf's edge onto
the base's rear corner as the base drove out of its sweep."""
RETREAT_DONE = 0.8
"""The share of ``RETREAT`` the hand must have backed off (measured) before the arm folds and
the base drives on, ..."""
RETREAT_TIMEOUT = 2.0
"""... or this long after letting go (s)."""
WIDEN_ANGLE = 1.65
"""On a push door it held open, the hand swings the leaf on to this angle (rad, 95°; the
scene's stop stands at 100°) while the base moves in, and lets go there: a closer swings a
released leaf back at 0.05-0.08 rad/s, and a 1.4-1.5 m leaf let go of at 75-86° came back
onto the base's side or the folding arm before the base was out of its sweep."""
WIDEN_SPEED = 0.1
"""How fast the hand swings the leaf on (rad/s): 0.14 m/s at a 1.4 m door's handle."""
WIDEN_TOLERANCE = 0.05
"""How close to ``WIDEN_ANGLE`` (rad, by the hand's turn) counts as there."""
ADVANCE_TIME = 6.0
"""Longest the base moves in while holding the door (s)."""
ADVANCE_SPEED = 0.1
"""Base speed while it moves in holding the door (m/s): at full speed, and turning onto the
centre line, the hand held 0.9 m ahead is swept faster than the arm can take back, and a
rigid bar grasp passed 100 N within 0.2 s (1.5 m doors)."""
HAND_OUT = 0.15
"""How far behind the wall (m) the hand withdraws along the door's normal before it rides
with the base."""
CLEAR_TIME = 4.0
"""Longest the hand may take back to its q_init position (s), in a straight line first: a
joint-space move from beside the leaf could sweep the arm through it."""
HOME_TIME = 20.0
"""Longest the arm may take back to q_init (s)."""
LEAF_MARGIN = 0.1
"""How far (m) the folded arm's sweep keeps off a pull door's leaf standing open on the
robot's side: the base backs away until its axle is ``arm_model.HOME_REACH`` + this from the
leaf. Pushed open by an RL ST4 turned 0.7 rad toward it, the folded hand stood on the leaf's
free edge (156 N)."""
FAR_FROM_HOME = 1.0
"""A joint error (rad) past which the move back to q_init sweeps the arm wide: an RL ST4 can
leave the arm in another inverse-kinematics branch (the elbow flipped, joint 4 4.5 rad from
q_init), and the straight joint-space move then swept the wrist into the open leaf (0.16 mm,
the guard-trained policy's 0.9 m Pull-CW lever door, the base backed off to HOME_REACH +
LEAF_MARGIN); the base then keeps ``FAR_SWEEP_MARGIN`` more off the leaf."""
FAR_SWEEP_MARGIN = 0.3
DRIVE_SPEED = 0.8
"""Base speed (m/s) through a push door's doorway once lined up, the hand off the door: at
``base.base_max_v`` (0.25 m/s) a 0.9 m door's 12 N·m closer brought the released leaf back onto
the base's side before its rear was past the leaf; at 0.5 m/s a 1.4 m door's 14 N·m closer
caught the rear corner, and a 1.1 m leaf swung back onto the folding elbow. (Past a pull door's leaf, on the robot's
side, the base keeps ``base.base_max_v``: at 0.5 m/s the folded wrist met a 0.9 m leaf, 114 N.)"""
LANE_MARGIN = 0.05
"""Driving on, the LiDAR watches the lane of the robot's width less this either side (m): the
jambs of a 0.75 m doorway stand 4.5 cm outside the robot's 0.66 m and stay out of it."""
BLOCKED_RETURNS = 10
"""Returns in that lane that make an obstacle: a shut leaf 0.5 m ahead fills it with about
130 (0.5° beams); a noisy beam or a jamb's corner gives one or two."""
STOP_MARGIN = 0.15
"""What the robot keeps (m) between its folded gripper and an obstacle in the lane, beyond
the distance it needs to stop from its speed (one period at it, then the drivers' ramp)."""
BACK_AWAY_SPEED = 0.1
"""Base speed (m/s) backing away from the open leaf."""
BACK_AWAY_MAX = 0.6
"""Longest back-away (m): turned side-on to the leaf, backing gains little distance."""


LEAF_CLEARANCE = 0.1
"""How far (m) the base's rear edge drives past the free edge of a push door's open leaf."""


def clear_of_leaf(cfg: APFConfig, hold_pos_door, psi_x: int, held: bool = True) -> float:
  """How far past the wall plane (m) the base drives through a door: ``passing.pass_distance``,
  and on a push door whose handle the hand held open (at ``hold_pos_door``, door frame), until
  its rear edge is ``LEAF_CLEARANCE`` past the leaf's free edge. A closer swings the released
  leaf back; a base standing in the leaf's sweep is hit from the side (0.9 m door, 12 N·m
  closer: the base stopped at 0.94 m, the leaf met it 4 s after release)."""
  if psi_x <= 0 or not held:
    return cfg.passing.pass_distance
  leaf_end = float(hold_pos_door[0]) + rs.HANDLE_BACKSET
  return max(cfg.passing.pass_distance, leaf_end + rs.BASE_LENGTH_REAR + LEAF_CLEARANCE)


def segment_distance(point, segment) -> float:
  """Horizontal distance (m) from ``point`` to the segment ``(a, b)`` (door frame)."""
  a, b = (np.asarray(e, float)[:2] for e in segment)
  p = np.asarray(point, float)[:2]
  t = np.clip(np.dot(p - a, b - a) / max(float(np.dot(b - a, b - a)), 1e-12), 0.0, 1.0)
  return float(np.linalg.norm(p - (a + t * (b - a))))


class PassThrough:
  def __init__(self, cfg: APFConfig, r: Readings, retreat_door=None, psi_x: int = 1,
               psi_y: int = 1, leaf=None, arc: DoorArc | None = None, angle: float = 0.0):
    """``retreat_door``: for a hand that holds nothing (it pushed the leaf), the door-frame
    direction (3,) to back off in; it skips moving in and letting go. On a push door
    (``psi_x`` > 0) a base turned past ``passing.pass_ready_yaw`` does not move in either: the hand
    lets go where it is, and, short of the doorway, the base backs straight out to
    ``passing.staging_depth`` before the arm folds back to q_init (``withdraw``: folded beside the
    leaf, the forearm swept into it), the hand coming out along the door's normal.
    ``leaf``: the hinge and free edge (door frame) of a pull door's leaf standing open on the
    robot's side; before the arm folds, the base backs away from it (``back_away``) until
    the fold clears it. ``arc`` and ``angle``: the opened door's arc (ST3-ST4's estimate)
    and angle; on a push door held open, the hand swings the leaf on to ``WIDEN_ANGLE``
    about the arc's hinge while the base moves in."""
    self.cfg, self.leaf = cfg, leaf
    self.line_y = base_planner.pass_line(psi_y)
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    h = hand_state(r)
    self.hold_pos, self.hold_rot = h.pos_door.copy(), h.rot_door.copy()
    self.phase, self.t = "advance", 0.0
    self.retreat_door = None if retreat_door is None else np.asarray(retreat_door, float)
    if self.retreat_door is not None:
      self.phase = "retreat"
    self.withdraw = None
    self.push = psi_x > 0
    self.arc, self.swing, self.swing_to, self.hinge = arc, 0.0, 0.0, None
    if self.push and self.retreat_door is None and arc is not None and angle < WIDEN_ANGLE:
      self.hinge = arc.hinge(h.pos_door, angle)
      self.swing_to = WIDEN_ANGLE - angle
    self.held_pos, self.held_rot = self.hold_pos, self.hold_rot
    self.drive_until = clear_of_leaf(cfg, self.hold_pos, psi_x, held=self.retreat_door is None)
    if (self.retreat_door is None and psi_x > 0
        and abs(float(wrap_angle(r.base_pose[2]))) > cfg.passing.pass_ready_yaw):
      self.phase = "release"  # too turned to move in holding the door: let go here
      if short_of_doorway(r.base_pose):  # and back out first
        self.withdraw = Staging(cfg, r.base_pose, self.line_y)

  def _swung(self, by: float):
    """The hand's hold pose (door frame) with the leaf swung on by ``by`` (rad) about the
    estimated hinge."""
    rz = rot_z(self.arc.rotation * by)
    pos = self.held_pos.copy()
    pos[:2] = self.hinge + rz[:2, :2] @ (self.held_pos[:2] - self.hinge)
    return pos, rz @ self.held_rot

  def _widened(self, h) -> bool:
    """Whether the leaf stands where the swing goes (by the hand's turn), if it swings."""
    if self.hinge is None:
      return True
    held = self.arc.angle(self.held_rot)
    return self.arc.angle(h.rot_door) - held >= self.swing_to - WIDEN_TOLERANCE

  def _in_lane(self, pose) -> bool:
    """Whether a square base off the doorway's line may still move in, holding a push door
    open: its front edge already stands between the jambs, so its sides clear them, and it
    moves in steering onto the line. (The policy left a 0.9 m door's base 7 cm to the latch
    side, its front 12 cm into the doorway: let go there to line up, the door closed while
    the base backed out.)"""
    front = float(pose[0]) + rs.BASE_LENGTH_FRONT * np.cos(float(pose[2]))
    return self.push and self.retreat_door is None and front > -rs.WALL_THICKNESS / 2

  def _drive_on(self, pose) -> tuple[float, float]:
    """The base command while the arm folds back: on a push door, lined up on the doorway's
    line, the base drives on through while the arm folds. A closer swings the released leaf
    back (0.2 rad in the 6 s the arm took to fold, 0.9 m door, 12 N·m closer) and, had the
    base waited, its side met the leaf in the doorway."""
    if not (self.push and self.withdraw is None and self.retreat_door is None
            and pose[0] < self.drive_until):
      return (0.0, 0.0)
    if short_of_doorway(pose):
      if not lined_up(pose, self.line_y, self.cfg):
        return (0.0, 0.0)  # ``Drive`` lines it up first
      line = self.line_y
    elif needs_squaring(pose, 1, self.cfg):
      return (0.0, 0.0)  # ``Drive`` squares it first
    else:
      line = float(pose[1])  # between the jambs: on along its lane, as ``Drive`` goes
    return base_planner.drive_to(pose, (self.drive_until + 0.2, line), self.cfg,
                                 max_v=DRIVE_SPEED)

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
      target, rot = _in_base(self.hold_pos, self.hold_rot, pose)
      base, feedforward = (0.0, 0.0), None
      if self.phase == "advance":
        if self.hinge is not None:
          self.swing = min(self.swing + WIDEN_SPEED * cfg.control_dt, self.swing_to)
          self.hold_pos, self.hold_rot = self._swung(self.swing)
          target, rot = _in_base(self.hold_pos, self.hold_rot, pose)
        # As far in as the arm's reach band allows, on the doorway's line.
        goal_x = self.hold_pos[0] - h.frames.arm_base[0] - cfg.base.reach_min
        squared = abs(float(wrap_angle(pose[2]))) <= cfg.passing.drive_align_yaw
        if not squared:
          # Turn square in place first, the hand holding the door: an RL ST4 leaves the base
          # turned 0.2-0.3 rad, and a closer shuts a door let go of there while the base
          # backs out to line up (a 0.9 m door closed in 8 s; the base then drove into it).
          goal_x = pose[0]
        elif not lined_up(pose, self.line_y, cfg) and not self._in_lane(pose):
          # No nearer the doorway than the wall's face, nor back, pulling the door with it.
          short = -rs.WALL_THICKNESS / 2 - cfg.base.side_margin - rs.BASE_LENGTH_FRONT
          goal_x = min(goal_x, max(pose[0], short))
        base = base_planner.drive_to(pose, (goal_x, self.line_y), cfg, max_v=ADVANCE_SPEED,
                                     max_omega=cfg.base.hold_max_omega)
        # Within the planner's deadband the base has stopped: waiting on gains nothing.
        moved_in = squared and abs(goal_x - pose[0]) <= base_planner.DEADBAND
        if (moved_in and self._widened(h)) or self.t > ADVANCE_TIME:
          self._next("release")
      elif self.phase == "release":
        if self.t > 3 * cfg.control_dt:
          self._next("retreat")
        cmd = hand_to(h, r, target, rot, cfg, self.pi)
        return Step(cmd, gripper=GRIPPER_OPEN)
      else:
        away = (rot[:, 0] if self.retreat_door is None
                else -to_base(self.retreat_door, pose[2]))
        target = target - RETREAT * min(self.t / RETREAT_TIME, 1.0) * away
        # The target's own speed fed forward: on the pose gain alone the hand lagged 0.1 m
        # behind it and had backed off 3 cm when the base drove on, dragging the fingers
        # along a lever held 86° open (1.4 m door, 108 N).
        moving = self.t <= RETREAT_TIME
        feedforward = np.r_[-(RETREAT / RETREAT_TIME) * away, np.zeros(3)] if moving else None
        backed = np.linalg.norm(h.pos_door - self.hold_pos) >= RETREAT_DONE * RETREAT
        if not moving and (backed or self.t > RETREAT_TIMEOUT):
          self._next("withdraw" if self.withdraw is not None
                     else "back_away" if self.leaf is not None else "clear")
          self.out_from = (h.pos_door.copy(), h.rot_door.copy(), float(pose[0]))
          self.q_hold = None
          if self.leaf is not None:  # how far from the leaf the base must stand to fold
            far = np.max(np.abs(arm_model.joint_error(Q_INIT, r.q))) > FAR_FROM_HOME
            self.clearance = (arm_model.HOME_REACH + LEAF_MARGIN
                              + (FAR_SWEEP_MARGIN if far else 0.0))
            self.back_from = pose[:2].copy()
      return Step(hand_to(h, r, target, rot, cfg, self.pi, base=base, feedforward=feedforward))
    if self.phase == "back_away":
      # Straight back along the heading, the hand held where it let go (door frame), until
      # the folded arm's sweep clears the leaf.
      pos0, rot0, _ = self.out_from
      done = (segment_distance(pose, self.leaf) >= self.clearance
              or np.linalg.norm(pose[:2] - self.back_from) >= BACK_AWAY_MAX)
      base = (0.0, 0.0) if done else (-BACK_AWAY_SPEED, 0.0)
      if done:
        self._next("clear")
      return Step(hand_to(h, r, *_in_base(pos0, rot0, pose), cfg, self.pi, base=base))
    if self.phase == "withdraw":
      # The base backs straight out along its heading (the staging's first phase). The hand
      # comes out of the doorway along the door's normal as the base gains depth, then rides
      # with the arm held still until the base can turn.
      base = self.withdraw(pose)
      pos0, rot0, x0 = self.out_from
      out = pos0 - np.array([x0 - pose[0], 0.0, 0.0])
      if self.q_hold is None and out[0] > -(rs.WALL_THICKNESS / 2 + HAND_OUT):
        cmd = hand_to(h, r, *_in_base(out, rot0, pose), cfg, self.pi, base=base)
      else:
        if self.q_hold is None:
          self.q_hold = r.q.copy()
        cmd, _ = joint_move(r, self.q_hold, cfg, base=base)
      if self.withdraw.failed:
        return Step(cmd, FAILED, self.withdraw.failed)
      if self.withdraw.backed_out and abs(base[0]) < 1e-3:
        self._next("clear")
      return Step(cmd)
    if self.phase == "clear":
      cmd = hand_to(h, r, HOME.ee_pos, HOME.ee_rot, cfg, self.pi, base=self._drive_on(pose))
      if np.linalg.norm(HOME.ee_pos - h.frames.ee_pos) < 0.03 or self.t > CLEAR_TIME:
        self._next("home")
      return Step(cmd)
    if self.phase == "home":
      cmd, err = joint_move(r, Q_INIT, cfg, base=self._drive_on(pose))
      if err < cfg.passing.home_tolerance:
        return Step(cmd, DONE, "arm at q_init")
      if self.t > HOME_TIME:
        return Step(cmd, FAILED, f"arm did not reach q_init (error {err:.2f} rad)")
      return Step(cmd)
    raise AssertionError(self.phase)


def _in_base(pos_door, rot_door, base_pose):
  """A hand pose held fixed in the door frame, as a target in the base frame at ``base_pose``."""
  return (to_base(pos_door - np.r_[base_pose[:2], 0.0], base_pose[2]),
          _door_to_base_rot(rot_door, base_pose[2]))


def _door_to_base_rot(rot_door: np.ndarray, base_yaw: float) -> np.ndarray:
  c, s = np.cos(base_yaw), np.sin(base_yaw)
  return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot_door


class Drive:
  """Autonomous driving, reduced to what this task needs: on through the doorway, lined up
  with it first (``staging``) where ST4 left the base turned or off its centre line."""

  def __init__(self, cfg: APFConfig, r: Readings, psi_x: int, psi_y: int,
               until: float | None = None):
    """``until``: how far past the wall plane (m) to drive (default ``passing.pass_distance``;
    ``PassThrough.drive_until`` for the door it let go of)."""
    self.cfg, self.t = cfg, 0.0
    self.until = cfg.passing.pass_distance if until is None else float(until)
    self.push = psi_x > 0
    self.line_y = base_planner.pass_line(psi_y)
    self.staging = None
    if needs_staging(r.base_pose, psi_x, self.line_y, cfg):
      self.staging = Staging(cfg, r.base_pose, self.line_y)
    elif psi_x > 0 and not short_of_doorway(r.base_pose):
      # Between a push door's jambs already: on along the lane it is in, where nothing
      # touches it; steering across to the line swung its rear corner into the leaf.
      self.line_y = float(r.base_pose[1])
      if needs_squaring(r.base_pose, psi_x, cfg):
        self.staging = Staging(cfg, r.base_pose, self.line_y, square_only=True)

  def __call__(self, r: Readings, scan=None) -> Step:
    """``scan``: the LiDAR's (ranges, angles), base frame, or None on a robot without one."""
    cfg = self.cfg
    if self.staging is not None and not self.staging.done:
      base = self.staging(r.base_pose)
      cmd, _ = joint_move(r, Q_INIT, cfg, base=base)
      if self.staging.failed:
        return Step(cmd, FAILED, self.staging.failed)
      return Step(cmd)
    self.t += cfg.control_dt
    base = base_planner.drive_to(r.base_pose, (self.until + 0.2, self.line_y), cfg,
                                 max_v=DRIVE_SPEED if self.push else None)
    cmd, _ = joint_move(r, Q_INIT, cfg, base=base)
    if r.base_pose[0] >= self.until:  # through already (a base that backed through)
      return Step(cmd, DONE, f"through the doorway: base at x = {r.base_pose[0]:.2f} m")
    blocked = self._blocked(r, scan, base) if scan is not None else None
    if blocked:
      cmd, _ = joint_move(r, Q_INIT, cfg)
      return Step(cmd, FAILED, blocked)
    if self.t > 30.0:
      return Step(cmd, FAILED, "did not get through the doorway in 30 s")
    return Step(cmd)

  def _blocked(self, r: Readings, scan, base: tuple[float, float]) -> str | None:
    """Why the robot must not drive on with ``base`` (v m/s, ω rad/s): an obstacle in the
    lane it turns onto nearer than it could stop from the speed it reaches this period.

    A leaf that a closer swung shut while the robot lined up stands across the doorway;
    driven into, the folded gripper met it at 409 N (an RL ST4's 0.9 m Push-CW door,
    re-latched, ``mjxdoor compare``). The lane bends with the turn: a base turned 0.33 rad
    toward a pull door's open leaf as it steered onto the line (0.75 m Pull-CW door after an
    RL pull) saw the leaf's face at a straight lane's edge 0.2 m ahead of the gripper, and
    turned away from it."""
    v, omega = base
    curvature = omega / v if v > 1e-3 else 0.0
    ahead = lidar.clear_ahead(*scan, rs.ROBOT_WIDTH / 2 - LANE_MARGIN, BLOCKED_RETURNS,
                              curvature)
    free = ahead - (arm_model.HOME_REACH - rs.LIDAR_XYZ[0])
    heading = np.array([np.cos(r.base_pose[2]), np.sin(r.base_pose[2])])
    now = float(r.base_vel[:2] @ heading)
    speed = max(now, min(v, now + rs.BASE_MAX_ACC * self.cfg.control_dt), 0.0)
    if speed == 0.0:  # standing (or backing away): nothing ahead to stop for
      return None
    stopping = speed * self.cfg.control_dt + speed ** 2 / (2 * rs.BASE_MAX_ACC) + STOP_MARGIN
    if free < stopping:
      return (f"the way ahead is blocked {max(free, 0.0):.2f} m in front of the gripper "
              "(a leaf swung shut?)")
    return None
