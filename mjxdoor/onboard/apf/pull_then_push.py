"""ST4 for a pull door: pull it with the grasp, then push it the rest of the way from inside.

Pulled, the handle swings toward the robot and then around to the far side of the leaf: past
about 60–70° the hand would have to reach around the leaf to keep holding it. So the hand
pulls to ``st4.pull_release_angle``, lets go, backs off, goes around the free edge — found from
the hinge and width the arc measured (``door_arc``) — and pushes the leaf's inner face with the
side of the gripper, along the arc, until the door is open. The base stays put: the pull
already backed it out of the leaf's sweep.

Leaf frame: ``u`` runs from the hinge along the leaf to its free edge, ``a`` is the closed
door's normal into the door (the hand's approach); both turn with the leaf, by ψx·ψy·θ.
The pull door's leaf sits between its handle face (offset 0 from the hinge axis along ``a``)
and its inner face (offset DOOR_THICKNESS).
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf import leaf_block, leaf_scan, workspace
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.controller import Command
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.opener import DoorOpener, PassHandoff
from mjxdoor.onboard.apf.readings import Readings, hand_state, to_base
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, hand_to
from mjxdoor.onboard.spatial import wrap_angle

GRIPPER_OPEN = 0.09
SIDE = rs.GRIPPER_HALF_WIDTH
"""Grasp point → the gripper's side face (m): the face that pushes."""
BACK_OFF = 0.12
WAYPOINT_TOLERANCE = (0.06, 0.06, 0.045)
"""Per waypoint (m): the two round the edge only have to clear it, the last one places the side."""
LEAD = 0.25
"""The push target runs at most this far (rad) ahead of the last angle felt: far enough to
find a leaf that the pull's estimate left behind."""
STALL_ANGLE = 0.02
"""A door that turned less than this (rad) in the last 10 periods has stopped."""
WAYPOINT_TIME = 6.0
PUSH_DEPTH = 0.01
"""How far the push target lies inside the leaf's face (m): keeps the side in contact."""
SHUT_ANGLE = 0.05
"""A released leaf the LiDAR places below this angle (rad) has swung shut: a closer did it."""
POLICY_SLOW_TIME = 5.0
POLICY_MIN_TURN = 0.05
"""A policy's pull that turned the door less than this (rad) in the last ``POLICY_SLOW_TIME``
(s) is too slow, and APF's pull takes over from where it is (``policy_slow``). APF's own pull
turns a door 0.1-0.2 rad/s; the real-door generalist crept a 0.9 m Pull-CW knob door from 19°
to 32° in 30 s and ST4 timed out (docs/FINDINGS.md)."""


def square_turn(yaw: float, cfg: APFConfig) -> float:
  """The base's turn rate (rad/s) toward square to the doorway while the side pushes the
  leaf, at most ``base.hold_max_omega``. A base a policy's pull left turned (0.44 rad, the
  generalist's 1.25 m Pull-CCW lever door) folded the elbow to its limit by 70°, the leaf
  still in the base's lane, and DRIVE stopped short of it; squared, it passes. (Squared, the
  hand-over generalist's 0.75 m Pull-CW lever door no longer needs the pass's back-away.)"""
  b = cfg.base
  return float(np.clip(b.heading_gain * wrap_angle(-yaw), -b.hold_max_omega, b.hold_max_omega))


def _rot2(a: float) -> np.ndarray:
  return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


class PullThenPush:
  """The ST4 subtask for ψx = −1; ``begin`` and ``step`` as ``DoorOpener``'s."""

  def __init__(self, cfg: APFConfig, psi_x: int, psi_y: int, handle=None):
    self.cfg, self.psi_x, self.psi_y = cfg, psi_x, psi_y
    self.rotation = psi_x * psi_y
    self.pull = DoorOpener(cfg, psi_x, psi_y, handle)
    self.handle = handle
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    self.phase, self.t = "pull", 0.0
    self.u0 = np.array([0.0, -float(psi_y)])
    self.a0 = np.array([1.0, 0.0])
    self.angle = 0.0
    self.history: list[float] = []
    self.retreat: np.ndarray | None = None  # set once the push from inside is done
    self.leaf: tuple[np.ndarray, np.ndarray] | None = None
    self.felt = False  # whether the push from inside has met the leaf
    self.t_released = 0.0  # time since the hand let go (s)
    self.taken_over = False
    """Whether APF's pull took the door from a policy's (``policy_slow``)."""
    self.measured = False
    """Whether the LiDAR has placed the leaf the hand let go of (``_measure_leaf``)..."""
    self.seen: tuple[np.ndarray, float] | None = None
    """... and the hinge and width it measured, if it saw the leaf."""
    self.blocked = False
    """Whether the base holds the leaf open (``leaf_block``): the pass then backs through."""
    self.resting: float | None = None
    """The blocked leaf's last angle by the LiDAR while the hand unhooks, where it saw it."""
    self.block_swing = leaf_block.swing_for(handle)
    """How far the hand swings the leaf for the block, and how the base goes round."""

  def begin(self, r: Readings, *args, **kw):
    self.pull.begin(r, *args, **kw)
    self.z = self.pull.start_z
    self.path = [self.arc.start_pos.copy()]  # the grasp point's way round, door frame

  @property
  def arc(self):
    return self.pull.arc

  @property
  def opened(self) -> bool:
    return self.phase == "done"

  def handoff(self) -> PassHandoff:
    """The pass's start: pushed from inside, the hand backs off along ``retreat`` (if it
    pulled alone — a policy's pull — it still holds the handle), the leaf on the robot's side."""
    return PassHandoff(retreat_door=self.retreat, leaf=self.leaf, arc=self.arc, angle=self.angle)

  @property
  def watches_leaf(self) -> bool:
    """Whether ``step`` wants the LiDAR's scan: from the pull's end until the door is open."""
    return self.phase in ("wrap", "unhook", "release", "back", "around", "push")

  def _leaf_angle(self, r: Readings, scan,
                  min_returns: int = leaf_scan.MIN_RETURNS) -> float | None:
    """The leaf's angle (rad) by the LiDAR, about the hinge it measured where it saw the leaf;
    None without a scan or where fewer than ``min_returns`` returns show it."""
    if scan is None:
      return None
    points = leaf_scan.scan_points_door(*scan, r.base_pose)
    hinge, width = self.seen or (self.hinge, self.width)
    return leaf_scan.leaf_angle(points, hinge, self.u0, self.rotation, width, min_returns)

  def _shut(self, r: Readings, scan) -> str | None:
    """A failure note if the LiDAR sees the released leaf shut, else None."""
    angle = self._leaf_angle(r, scan)
    if angle is None or angle >= SHUT_ANGLE:
      return None
    return (f"pull door: the leaf swung shut ({np.degrees(angle):.0f}° by the LiDAR) "
            f"{self.t_released:.1f} s after the hand let go at "
            f"{np.degrees(self.release_angle):.0f}°, before the hand was round its edge "
            "(a closer)")

  def _measure_leaf(self, r: Readings, scan) -> None:
    """The leaf's hinge and free edge from the LiDAR as the hand lets go, where it sees the
    leaf (``leaf_scan.leaf_line``), for the watch for a shut leaf (``_shut``) and the failure
    notes. The pull's estimate, from the grasp point's path, read a 1.25 m leaf as 1.35 m after
    a policy's pull (its grip slid along the lever): watched about that hinge, a leaf a
    closer had shut went unseen, and ST4 blamed the width. The LiDAR's was within 5 mm of the
    hinge, 1° of the angle and 3 cm of the edge. The way round keeps the pull's estimate: on
    it the hand got round every pull door of the grid, and with the LiDAR's it stopped 10 cm
    short of the last waypoint once (the hand-over generalist's 1.25 m Pull-CCW lever door)."""
    points = leaf_scan.scan_points_door(*scan, r.base_pose)
    line = leaf_scan.leaf_line(points, self.hinge, self.u0, self.rotation, self.release_angle,
                               self.arc.hinge_x, self.width)
    if line is not None:
      self.seen = (line.hinge, float(np.clip(line.edge + rs.DOOR_GAP, *rs.DOOR_WIDTH_RANGE)))

  def _u(self, angle):
    return _rot2(self.rotation * angle) @ self.u0

  def _a(self, angle):
    return _rot2(self.rotation * angle) @ self.a0

  def _point(self, angle, along, off) -> np.ndarray:
    """Door-frame point (3,) ``along`` the leaf from the hinge and ``off`` its axis along a."""
    p = self.hinge + along * self._u(angle) + off * self._a(angle)
    return np.array([p[0], p[1], self.z])

  def _hand_rot(self, angle, toe_in: float = 0.0) -> np.ndarray:
    """Hand axes (door frame) pointing along the leaf toward the hinge, z up; ``toe_in``
    (rad) turns the fingertips toward the leaf's inner face (the wrist away from it)."""
    x = -(np.cos(toe_in) * self._u(angle) + np.sin(toe_in) * self._a(angle))
    return np.array([[x[0], -x[1], 0.0], [x[1], x[0], 0.0], [0.0, 0.0, 1.0]])

  def _go(self, r, h, target_door, rot_door, max_linear=None, base=None):
    """The APF step toward a hand pose (door frame); the base by the workspace checker, or
    ``base`` (v, ω) where given."""
    yaw = r.base_pose[2]
    target = to_base(target_door - np.r_[r.base_pose[:2], 0.0], yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot_door
    # Workspace checker: a hand target too close to (or far from) the arm moves the base,
    # and one out of reach at its side turns it. Going round the edge, the hand holds
    # nothing, and the base keeps each waypoint at ``st4.around_reach``.
    cfg, b = self.cfg, self.cfg.base
    if base is not None:
      cmd = hand_to(h, r, target, rot, cfg, self.pi, max_linear=max_linear, base=base)
      return cmd, float(np.linalg.norm(target_door - h.pos_door))
    band = ((cfg.st4.around_reach, cfg.st4.around_reach) if self.phase == "around"
            else (b.reach_min, b.reach_max))
    v = workspace.reach_speed(target, h.frames.arm_base, *band, b.base_gain)
    omega = workspace.reach_turn(target, h.frames.arm_base, b.reach_max, b.heading_gain,
                                 b.hold_max_omega)
    if self.phase == "push" and omega == 0.0:
      omega = square_turn(r.base_pose[2], cfg)
    base = (float(np.clip(v, -b.base_max_v, b.base_max_v)), omega)
    cmd = hand_to(h, r, target, rot, cfg, self.pi, max_linear=max_linear, base=base)
    return cmd, float(np.linalg.norm(target_door - h.pos_door))

  def _next(self, phase):
    self.phase, self.t = phase, 0.0
    self.pi.reset()

  def policy_slow(self, control_dt: float) -> bool:
    """Whether the pull so far, a policy's, turned the door less than ``POLICY_MIN_TURN`` in
    the last ``POLICY_SLOW_TIME`` (the door's angle by the hand's turn, ``pull.history``)."""
    periods = int(round(POLICY_SLOW_TIME / control_dt))
    hist = self.pull.history[-periods:]
    return len(hist) == periods and max(hist) - min(hist) < POLICY_MIN_TURN

  def track_pull(self, r: Readings) -> str | None:
    """The pull phase's bookkeeping, whoever pulls (APF's opener, or an RL ST4 policy, which
    then calls ``self.pull.observe`` first): the door angle and the grasp point's path; at
    ``st4.pull_release_angle``, or a stall past 0.6 rad, the hinge and width the release needs,
    and on to the release. A failure note, or None."""
    cfg = self.cfg
    self.angle = self.pull.angle
    h = hand_state(r)
    self.path.append(h.pos_door[:2].copy())
    hist = self.pull.history[-10:]
    stalled = len(hist) == 10 and max(hist) - min(hist) < STALL_ANGLE and self.angle > 0.6
    if self.angle >= cfg.st4.pull_release_angle or stalled:
      # Where the leaf is matters from here on (the hand lets go and must find its edge
      # and face): from the path when it is a good arc, else from the hand's turn.
      fitted = self.arc.fit_path(self.path)
      if fitted is not None:
        self.hinge, self.angle = fitted
      else:
        self.hinge = self.arc.hinge(h.pos_door, self.angle)
      if self.hinge is None:
        return "pull door: no hinge estimate"
      self.width = float(np.clip(2 * abs(self.hinge[1]), *rs.DOOR_WIDTH_RANGE))
      self.edge = self.width - rs.DOOR_GAP
      self.release_angle = self.angle
      self.t_released = 0.0
      self.hold = h.pos_door.copy(), h.rot_door.copy()
      if cfg.st4.pull_block and leaf_block.can_block(self.width):
        self.base_start = r.base_pose.copy()
        self.block = leaf_block.block_pose(self.hinge, self.width, self.rotation, self.u0,
                                           self.a0, self.block_swing)
        self.swing = self.release_angle
        self._next("wrap")
      else:
        self._next("release")
    return None

  def _short_of_block(self, r: Readings, scan, err: float) -> str | None:
    """Why the swing left the leaf short of the base's corner, or None if it did not: by the
    LiDAR where it sees the leaf, else by the hand's lag ``err`` (m) behind its target. After
    a policy's pull the grip has slid along the lever, and the hand lagged 0.13–0.15 m with
    the leaf at 81–84°. The held leaf shows 8–19 returns; a stray one (the latch-side wall)
    only pulls the reading down, toward letting go."""
    seen = self._leaf_angle(r, scan)
    if seen is not None:
      if seen < self.block_swing.rest_angle - leaf_block.PAST_CORNER:
        return f"the LiDAR reads the leaf at {np.degrees(seen):.0f}°"
      return None
    return f"{err:.2f} m off the handle's arc" if err > leaf_block.HOLD_TOLERANCE else None

  def _block_step(self, r: Readings, scan) -> Step:
    """The block (``leaf_block``): swing the leaf on to the grasp's angle holding the handle
    while the base goes to the block pose, let go, unhook."""
    cfg, lb, plan = self.cfg, leaf_block, self.block_swing
    h = hand_state(r)
    if self.phase == "wrap":
      radius = float(np.linalg.norm(self.hold[0][:2] - self.hinge))
      self.swing = min(self.swing + cfg.st4.open_speed * cfg.control_dt / radius, plan.angle)
      pos, rot = lb.swung(*self.hold, self.hinge, self.swing - self.release_angle, self.rotation)
      span = plan.angle - self.release_angle
      # The base keeps pace with the hand's target, a little ahead of the hand: following the
      # hand's own way round instead, it lagged, and the arm ran out of reach on 1.5 m leaves.
      share = 1.0 if span <= 0 else (self.swing - self.release_angle) / span
      turn = float(wrap_angle(self.block[2] - self.base_start[2]))
      goal = self.base_start + share * np.r_[self.block[:2] - self.base_start[:2], turn]
      max_turn = cfg.base.hold_max_omega if plan.holding_turn else cfg.base.base_max_omega
      cmd, err = self._go(r, h, pos, rot, base=lb.track_pose(r.base_pose, goal, cfg, max_turn))
      self.angle = self.swing
      swung_for = span * radius / cfg.st4.open_speed
      if self.swing >= plan.angle and self.t >= plan.settle_time + swung_for:
        short = self._short_of_block(r, scan, err)
        if short:
          # Short of the block: let go where the leaf is and push it on from inside, as
          # without the block (a door without a closer still opens that way).
          start, now = self.hold[0][:2] - self.hinge, h.pos_door[:2] - self.hinge
          self.release_angle += self.rotation * float(wrap_angle(
              np.arctan2(now[1], now[0]) - np.arctan2(start[1], start[0])))
          self.angle, self.edge = self.release_angle, self.width - rs.DOOR_GAP
          self.hold = h.pos_door.copy(), h.rot_door.copy()
          self.t_released = 0.0
          self._next("release")
          return Step(cmd, note=f"pull door: the hand could not swing the leaf to "
                      f"{np.degrees(plan.angle):.0f}° ({short}): letting go to push it on "
                      "from inside")
        self.hold = h.pos_door.copy(), h.rot_door.copy()
        self._next("let go")
      return Step(cmd, note=f"door at {np.degrees(self.angle):.0f}° (estimated), the base "
                  "going round to block it")
    if self.phase == "let go":
      cmd, _ = self._go(r, h, *self.hold, base=(0.0, 0.0))
      if self.t >= lb.LET_GO_TIME:
        self._next("unhook")
      return Step(cmd, gripper=GRIPPER_OPEN)
    u, a = (np.r_[e, 0.0] for e in lb.leaf_axes(plan.angle, self.rotation, self.u0, self.a0))
    back = min(self.t / 1.0, 1.0)
    out = float(np.clip((self.t - 1.0) / 1.5, 0.0, 1.0))
    target = self.hold[0] - lb.UNHOOK_BACK * back * a + lb.UNHOOK_OUT * out * u
    cmd, _ = self._go(r, h, target, self.hold[1], base=(0.0, 0.0))
    # Watched while the hand unhooks: a leaf the base does not hold swings shut in the LiDAR's
    # open view. One resting on the base's corner is seen at a graze, or not at all.
    seen = self._leaf_angle(r, scan, lb.REST_RETURNS)
    if seen is not None:
      self.resting = seen
      if seen < plan.rest_angle - lb.REST_TOLERANCE:
        return Step(Command.stop(), FAILED, "pull door: the leaf did not come to rest on the "
                    f"base: {np.degrees(seen):.0f}° by the LiDAR {self.t:.1f} s into unhooking, "
                    f"let go at {np.degrees(self.angle):.0f}°")
    if self.t >= lb.UNHOOK_TIME:
      self.phase, self.blocked = "done", True
      self.leaf = (self.hinge.copy(), self.hinge + self.width * u[:2])
      lidar = "" if self.resting is None else f", {np.degrees(self.resting):.0f}° by the LiDAR"
      return Step(cmd, DONE, f"door at {np.degrees(self.angle):.0f}° (estimated), held open by "
                  f"the base{lidar}")
    return Step(cmd, gripper=GRIPPER_OPEN)

  def step(self, r: Readings, scan=None) -> Step:
    """``scan``: the LiDAR's (ranges, angles), base frame, while ``watches_leaf`` (or None)."""
    cfg = self.cfg
    self.t += cfg.control_dt
    if self.phase == "pull":
      s = self.pull.step(r)
      why = self.track_pull(r)
      return Step(s.command, FAILED, why) if why else Step(s.command, note=s.note)
    if self.phase in ("wrap", "let go", "unhook"):
      if scan is not None and not self.measured:
        self.measured = True  # once, as the wrap begins: the LiDAR places the leaf the
        self._measure_leaf(r, scan)  # hand swings and the base blocks
        if self.seen and np.linalg.norm(self.seen[0] - self.hinge) > leaf_block.HINGE_DISAGREEMENT:
          self.hinge, self.width = self.seen
          self.block = leaf_block.block_pose(self.hinge, self.width, self.rotation, self.u0,
                                             self.a0, self.block_swing)
      return self._block_step(r, scan)
    self.t_released += cfg.control_dt
    if scan is not None and not self.measured:
      self.measured = True  # once, as the hand lets go: the leaf is still where the pull left it
      self._measure_leaf(r, scan)
    shut = self._shut(r, scan) if scan is not None and not self.felt else None
    if shut:
      return Step(Command.stop(), FAILED, shut)
    h = hand_state(r)
    a1 = self.release_angle
    t_leaf = rs.DOOR_THICKNESS
    if self.phase == "release":
      cmd, _ = self._go(r, h, self.hold[0], self.hold[1])
      if self.t > 3 * cfg.control_dt:
        self._next("back")
      return Step(cmd, gripper=GRIPPER_OPEN)
    if self.phase == "back":
      target = self.hold[0] - BACK_OFF * min(self.t / 1.2, 1.0) * np.r_[self._a(a1), 0.0]
      cmd, err = self._go(r, h, target, self.hold[1])
      if self.t > 1.4:
        self.waypoints = [
            (self._point(a1, self.edge + 0.15, -0.10), self._hand_rot(a1)),
            (self._point(a1, self.edge + 0.15, t_leaf + SIDE + 0.04), self._hand_rot(a1)),
            (self._point(a1, self.edge - 0.12, t_leaf + SIDE + 0.02),
             self._hand_rot(a1, cfg.st4.pull_push_toe_in))]
        self._next("around")
      return Step(cmd, gripper=GRIPPER_OPEN)
    if self.phase == "around":
      target, rot = self.waypoints[0]
      cmd, err = self._go(r, h, target, rot)
      if err < WAYPOINT_TOLERANCE[3 - len(self.waypoints)]:
        self.waypoints.pop(0)
        self.t = 0.0
        if not self.waypoints:
          self.along = self.edge - 0.12
          self.push_angle = a1
          self.felt = False  # whether the push has met the leaf yet
          self._next("push")
      elif self.t > WAYPOINT_TIME:
        return Step(cmd, FAILED, f"pull door: hand could not get round the leaf ({err:.2f} m off)")
      return Step(cmd)
    # Push: the target runs ahead along the arc at open_speed; the door's angle is read from
    # where the hand is, its side on the inner face.
    off = t_leaf + SIDE
    v = h.pos_door[:2] - self.hinge
    leaf = self.along * self.u0 + off * self.a0
    rel = np.arctan2(v[1], v[0]) - np.arctan2(leaf[1], leaf[0])
    # Only a hand that feels the leaf knows where it is. Out of contact the leaf is no nearer
    # than the hand, which pushes from its inner side: a leaf that a push sent swinging ahead
    # of the hand (a 1.5 m bar door coasting to 73° while the estimate held 56°) would
    # otherwise stay out of the reach of the target, which runs at most LEAD ahead.
    hand_angle = float(self.rotation * np.angle(np.exp(1j * rel)))
    if np.linalg.norm(h.wrench[:3]) > cfg.st2.contact_force:
      self.angle = hand_angle
      self.felt = True
    else:
      self.angle = max(self.angle, hand_angle)
    self.history.append(self.angle)
    step = cfg.st4.open_speed * cfg.control_dt / self.along
    self.push_angle = min(self.push_angle + step, self.angle + LEAD,
                          cfg.st4.open_target_angle + 0.05)
    target = self._point(self.push_angle, self.along, off - PUSH_DEPTH)
    cmd, _ = self._go(r, h, target, self._hand_rot(self.push_angle, cfg.st4.pull_push_toe_in),
                      max_linear=cfg.st4.open_speed)
    hist = self.history[-10:]
    stalled = len(hist) == 10 and max(hist) - min(hist) < STALL_ANGLE
    wide = rs.clear_width(self.width, self.angle) >= rs.ROBOT_WIDTH + cfg.st4.pass_clearance
    if self.angle >= cfg.st4.open_target_angle or (stalled and wide):
      if not self.felt:
        # The hand swept the whole arc without meeting the leaf: it came round on the leaf's
        # near side, as when the edge lies farther out than the pull's estimate. The leaf
        # still stands where the pull left it, and the pass would drive into it (167 N on
        # the 1.5 m Pull-CCW lever door, estimated 1.29 m wide).
        seen = "" if self.seen is None else f"; the LiDAR read {self.seen[1]:.2f} m"
        return Step(cmd, FAILED, "pull door: the push never met the leaf (its estimate, "
                    f"{self.width:.2f} m wide, is off{seen})")
      self.phase = "done"
      self.retreat = np.r_[self._a(self.angle), 0.0]
      self.leaf = (self.hinge.copy(), self.hinge + self.width * self._u(self.angle))
      return Step(cmd, DONE, f"door at {np.degrees(self.angle):.0f}° (estimated), pushed from inside")
    return Step(cmd, note=f"door at {np.degrees(self.angle):.0f}° (estimated)")
