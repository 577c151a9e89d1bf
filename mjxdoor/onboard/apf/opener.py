"""ST4 by APF: open the door the hand holds, along the arc it discovers (SPEC §6).

Position controller: the hand's twist along the arc's tangent at ``st4.open_speed``, with the
turn that keeps the grip on the leaf, and a pose hold on the passive axes (height, roll,
pitch) toward where the door would carry the hand. Workspace checker: ``base_planner``.
Force feedback and IK: ``controller.step``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf import base_planner, controller
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.door_arc import DoorArc
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state, to_base
from mjxdoor.onboard.apf.subtask import DONE, Step, rot_z


WIDTH_FROM_ANGLE = 0.3
"""Door angle (rad) from which the arc's width estimate is used."""
WIDTH_SMOOTHING = 0.2
"""Per-period weight of a new width estimate."""
STALL_PERIODS = 10
STALL_ANGLE = 0.01
"""A door that turned less than this (rad) over STALL_PERIODS periods has stopped."""
GOAL_SMOOTHING = 0.3
"""Per-period weight of a new base goal."""


class PassHandoff(NamedTuple):
  """What an opened door hands the pass (``PassThrough``'s keyword arguments)."""

  retreat_door: np.ndarray | None
  """For a hand that pushed the leaf from inside (holding nothing): the door-frame direction
  (3,) to back off in. None while the hand holds the handle."""
  leaf: tuple[np.ndarray, np.ndarray] | None
  """A pull door's leaf standing open on the robot's side: its hinge and free edge (door frame)."""
  arc: DoorArc | None
  """The opened door's arc, as ST3-ST4 estimated it."""
  angle: float
  """The door angle (rad) the pass swings the leaf on from."""


class DoorOpener:
  """Call ``begin`` once with the hand on the unlatched handle, then once per period."""

  watches_leaf = False
  """The hand holds a push door's leaf throughout: ``step`` wants no LiDAR scan
  (``PullThenPush`` does from the pull's end)."""
  blocked = False
  """The pass takes a push door from the hand (``PullThenPush``'s base may hold a pull door
  open instead: ``leaf_block``)."""

  def __init__(self, cfg: APFConfig, psi_x: int, psi_y: int, handle=None):
    """``handle``: the handle held (a ``HandleType``; None: not known), which paces the
    hand's turn (``st4.turn_radius``)."""
    self.cfg, self.psi_x, self.psi_y, self.handle = cfg, psi_x, psi_y, handle
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    self.arc: DoorArc | None = None
    self.angle = 0.0
    # Until the arc measures it, assume the narrowest door: the base keeps most clearance.
    self.width = rs.DOOR_WIDTH_RANGE[0]
    self.path: list[np.ndarray] = []  # the grasp point's, door frame (``begin`` starts it)
    self.taken_over = False
    """Whether this opener took the door from an RL ST4 (``guard.rl_push_handover_angle``)."""

  def begin(self, r: Readings, closed_pos=None, closed_rot=None, normal=(1.0, 0.0, 0.0)):
    """Start opening from the readings ``r``. ``closed_pos`` (3,) and ``closed_rot`` (3, 3):
    the hand's pose in the door frame while the door was still closed (before ST3 moved
    it), the arc's origin; by default the pose in ``r`` (a closed door). ``normal``: the
    closed door's normal in the door frame (ST1's estimate)."""
    h = hand_state(r)
    pos = h.pos_door if closed_pos is None else np.asarray(closed_pos)
    rot = h.rot_door if closed_rot is None else np.asarray(closed_rot)
    self.arc = DoorArc.start(self.psi_x, self.psi_y, pos, rot, normal, self.cfg.st4.radius_prior)
    self.start_rot = rot.copy()
    self.start_z = float(pos[2])
    self.posture = r.q.copy()
    self.goal_x = None
    self.history: list[float] = []
    self.path = [self.arc.start_pos[:2].copy()]  # the grasp point's, door frame
    self.path_angle: float | None = None
    self.pi.reset()

  def observe(self, h) -> float:
    """The door angle (rad) the hand's turn gives (``h``: ``hand_state``), recorded in the
    history the stall checks read; whoever moves the hand (this opener, or a policy)."""
    self.angle = self.arc.angle(h.rot_door)
    self.history.append(self.angle)
    self.path_angle = None  # ``observe_policy`` reads it anew; APF's own push has none
    return self.angle

  def observe_policy(self, h) -> float:
    """``observe`` for a hand a policy moves: the larger of the hand's turn and the turn along
    a circle fitted to the grasp point's path (``DoorArc.fit_path``). A knob lets the hand
    yaw behind the leaf, so its turn reads low: the guard-trained policy's 0.75 m Push-CW
    knob door stood at its 100° stop while the hand's turn read 87°, and the policy pushed
    on against the stop until ST4 timed out."""
    self.observe(h)
    self.path.append(h.pos_door[:2].copy())
    fitted = self.arc.fit_path(self.path)
    self.path_angle = None if fitted is None else fitted[1]
    if fitted is not None and fitted[1] > self.angle:
      self.angle = self.history[-1] = fitted[1]
    return self.angle

  @property
  def pass_angle(self) -> float:
    """The door angle the pass swings the leaf on from (``PassThrough``'s ``angle``). After a
    policy's push, the angle along the grasp point's fitted path where there is one: a
    policy may also yaw the hand ahead of the leaf, and its turn then reads high (92° on a
    1.25 m lever door standing at 86°; the path read 84°), so the pass let the leaf go at
    88°, 7° short of ``WIDEN_ANGLE``, and the closer swung it back onto the base. Else the turn."""
    return self.angle if self.path_angle is None else self.path_angle

  def handoff(self) -> PassHandoff:
    """The pass's start: the hand holds the handle of a door opened to ``pass_angle``."""
    return PassHandoff(retreat_door=None, leaf=None, arc=self.arc, angle=self.pass_angle)

  def __call__(self, r: Readings) -> controller.Command:
    cfg, arc = self.cfg, self.arc
    h = hand_state(r)
    angle = self.observe(h)
    self.path.append(h.pos_door[:2].copy())
    radius = arc.radius(h.pos_door, angle) if angle > 0 else cfg.st4.radius_prior
    hinge = arc.hinge(h.pos_door, angle)
    if hinge is not None and angle > WIDTH_FROM_ANGLE:  # long enough an arc; smooth it
      width = float(np.clip(2 * abs(hinge[1]), *rs.DOOR_WIDTH_RANGE))
      self.width += WIDTH_SMOOTHING * (width - self.width)
    speed = cfg.st4.open_speed if angle < cfg.st4.open_target_angle else 0.0
    twist = arc.opening_twist(max(angle, 0.0), cfg.st4.turn_radius(radius, self.handle), speed)
    # Passive axes: hold the height, and the roll/pitch the leaf would give the hand.
    hold = controller.pose_twist(h.pos_door, h.rot_door,
                                 np.r_[h.pos_door[:2], self.start_z],
                                 rot_z(arc.rotation * angle) @ self.start_rot,
                                 cfg.arm.pose_gain, cfg.arm.max_linear_speed,
                                 cfg.arm.max_angular_speed)
    twist[2:5] += hold[2:5]
    yaw = r.base_pose[2]
    goal = base_planner.hold_door_goal(r.base_pose, h.pos_door[:2],
                                       h.frames.arm_base[0], self.width, angle, self.psi_x, cfg)
    # A goal that jumps with every period's force makes the base chatter: low-pass it.
    self.goal_x = goal[0] if self.goal_x is None else self.goal_x + GOAL_SMOOTHING * (
        goal[0] - self.goal_x)
    base = base_planner.drive_to(r.base_pose, (self.goal_x, goal[1]), cfg,
                                 max_omega=cfg.base.hold_max_omega)
    return controller.step(h.frames, r.q, h.wrench, to_base(twist, yaw), base, self.pi, cfg,
                           posture=self.posture)

  @property
  def opened(self) -> bool:
    """At the target angle, or no longer opening (a stop, a wall) but wide enough to pass.
    Stalled, the angle is the larger of the hand's turn and the grasp point's fitted path's
    (``DoorArc.fit_path``): held against a stiff knob spring and a closer, the hand yaws
    behind the leaf, and a 1.5 m Push-CCW knob door stalled at 64° by the hand's turn while
    its path said 70° (real doors, seeds 0–2: not open after 40 s)."""
    hist = self.history[-STALL_PERIODS:]
    stalled = len(hist) == STALL_PERIODS and max(hist) - min(hist) < STALL_ANGLE
    angle = self.angle
    if stalled and angle < self.cfg.st4.open_enough_angle and len(self.path) > 2:
      fitted = self.arc.fit_path(self.path)
      angle = max(angle, fitted[1]) if fitted is not None else angle
    wide = rs.clear_width(self.width, angle) >= rs.ROBOT_WIDTH + self.cfg.st4.pass_clearance
    return self.angle >= self.cfg.st4.open_target_angle or (
        angle >= self.cfg.st4.open_enough_angle and stalled and wide)

  def step(self, r: Readings):
    """The subtask interface: a ``Step`` that is done once the door is open."""
    cmd = self(r)
    return Step(cmd, DONE if self.opened else "running",
                f"door at {np.degrees(self.angle):.0f}° (estimated)")
