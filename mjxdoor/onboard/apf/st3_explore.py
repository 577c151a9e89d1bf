"""ST3: the door's kinematics from exploratory motion and the wrist force (SPEC §6).

Push along x (the door normal, the base faces the door after ST1): if the hand travels
``st3.explore_free_distance`` while |σ_x| stays under Ω_x the door opens by pushing (ψx = +1);
if σ_x reaches Ω_x first it is blocked that way, and the same test is run pulling (ψx = −1);
blocked both ways, the door is still latched (a failed unlatch). Then the hand opens the door
compliantly — the low limits on y and yaw let the leaf steer it — until it has moved δ_x
along x. Held by the handle, the hand turns with the leaf; it also drifts sideways, but after
δ_x only by R(1 − cos θ) ≈ δ_x²/2R, a few millimetres, whereas its heading has changed by
δ_x/R ≈ 0.1 rad. ψy (+1 when the handle goes to the robot's left) is read from that turn —
of the handle's axis, fixed in the hand (``door_arc``): ψx·ψy = its sign (counter-clockwise
positive). The hand turns only as fast as its yaw-torque feedback lets it, so the grasp's own
twist makes up the rest: the turn read is the hand's heading change plus the yaw torque's
change over ``st3.grasp_yaw_stiffness``. A closer's door leaves the heading alone far behind
(a 1.1 m knob door: 0.09 rad of leaf, 0.001 of hand). The lateral drift is reported with it,
but it is too small, and too much bent by the hand's compliance, to decide on. CW iff
ψx·ψy = −1 (``door_types``).
"""
from __future__ import annotations

import numpy as np

from mjxdoor.door_types import OpeningType
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.door_arc import DoorArc
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, hand_to, rot_z

MIN_TURN = 0.006
"""The heading change (rad) after δ_x below which ψy cannot be read."""


def opening_type(psi_x: int, psi_y: int) -> OpeningType:
  """The opening type of (ψx, ψy)."""
  for t in OpeningType:
    if t.psi_x == psi_x and t.psi_y == psi_y:
      return t
  raise ValueError(f"no opening type has psi_x={psi_x}, psi_y={psi_y}")


class ExploreDoor:
  def __init__(self, cfg: APFConfig, r: Readings, normal=(1.0, 0.0, 0.0)):
    """``normal``: the closed door's horizontal normal in the door frame (ST1)."""
    self.cfg = cfg
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    h = hand_state(r)
    self.start_pos, self.start_rot = h.frames.ee_pos.copy(), h.frames.ee_rot.copy()
    self.start_pos_door, self.start_rot_door = h.pos_door.copy(), h.rot_door.copy()
    self.normal = np.asarray(normal, float)
    # The handle's axis, fixed in the hand, turns with the leaf only (door_arc).
    self.arc = DoorArc.start(1, 1, h.pos_door, h.rot_door, self.normal, cfg.st4.radius_prior,
                             h.wrench[5], cfg.st3.grasp_yaw_stiffness)
    self.phase, self.t, self.offset = "push", 0.0, 0.0
    self.blocked: list[int] = []
    self.psi_x = self.psi_y = 0
    self.lateral = self.turn = 0.0

  def _limits(self) -> np.ndarray:
    """High on x, where the door's resistance is measured; low elsewhere, y and yaw
    included, so that the hand follows the arc of a door that gives way."""
    fb = self.cfg.feedback
    force, torque = fb.force_limit_passive, fb.torque_limit_passive
    return np.array([self.cfg.st3.explore_force_threshold * 1.5, force, force,
                     torque, torque, torque])

  def __call__(self, r: Readings) -> Step:
    cfg = self.cfg
    h = hand_state(r)
    self.t += cfg.control_dt
    moved = float((h.frames.ee_pos - self.start_pos)[0])
    if self.phase in ("push", "pull", "return"):
      sign = {"push": 1, "pull": -1, "return": 0}[self.phase]
      if self.phase == "return":
        self.offset += -np.sign(self.offset) * min(abs(self.offset),
                                                   cfg.st3.explore_speed * cfg.control_dt)
      else:
        self.offset += sign * cfg.st3.explore_speed * cfg.control_dt
      target = self.start_pos + np.array([self.offset, 0.0, 0.0])
      # y and yaw yield here too: a door that gives way does so on an arc, and a straight
      # pull against the arc would read as a blocked door.
      cmd = hand_to(h, r, np.r_[target[0], h.frames.ee_pos[1], target[2]], self._follow_rot(h),
                    cfg, self.pi, limits=self._limits())
      if self.phase == "return":
        if abs(self.offset) < 1e-9 and abs(moved) < 0.005:
          self.phase, self.t = "pull", 0.0
          self.pi.reset()
        return Step(cmd)
      if -sign * h.wrench[0] > cfg.st3.explore_force_threshold:  # the door pushes back
        self.blocked.append(sign)
        if len(self.blocked) == 2:
          return Step(_hold(h, r, cfg, self.pi), FAILED,
                      "door blocked both ways: still latched (unlatch failed)")
        self.phase, self.t = "return", 0.0
        self.pi.reset()
        return Step(_hold(h, r, cfg, self.pi), note=f"{self.phase}: blocked")
      if sign * moved > cfg.st3.explore_free_distance:
        self.psi_x = sign
        self.phase, self.t = "open", 0.0
        self.pi.reset()
        return Step(cmd, note=f"psi_x = {sign:+d}")
      if self.t > cfg.st3.explore_timeout:
        return Step(cmd, FAILED,
                    f"{self.phase}: neither moved nor blocked in {cfg.st3.explore_timeout} s")
      return Step(cmd)
    # Compliant opening along ψx: y and yaw yield to the leaf.
    self.offset += self.psi_x * cfg.st3.explore_speed * cfg.control_dt
    target = self.start_pos + np.array([self.offset, h.frames.ee_pos[1] - self.start_pos[1], 0.0])
    cmd = hand_to(h, r, target, self._follow_rot(h), cfg, self.pi, limits=self._limits())
    if self.psi_x * moved >= cfg.st3.delta_x:
      self.turn = self.arc.angle(h.rot_door, h.wrench[5])  # counter-clockwise positive
      self.lateral = float((h.pos_door - self.start_pos_door)[1])
      if abs(self.turn) < MIN_TURN:
        return Step(cmd, FAILED, f"door turned only {self.turn:.3f} rad after δ_x: no ψy")
      self.psi_y = int(self.psi_x * np.sign(self.turn))
      kind = opening_type(self.psi_x, self.psi_y)
      return Step(_hold(h, r, cfg, self.pi), DONE,
                  f"psi_x={self.psi_x:+d}, psi_y={self.psi_y:+d} ({kind.value}); hand turned "
                  f"{self.turn:+.3f} rad, drifted {self.lateral:+.4f} m sideways")
    if self.t > 3 * cfg.st3.explore_timeout:
      return Step(cmd, FAILED, "compliant opening did not reach δ_x")
    return Step(cmd)

  def _follow_rot(self, h) -> np.ndarray:
    """The start orientation turned to the hand's present heading: yaw is left free."""
    yaw = float(np.arctan2(h.frames.ee_rot[1, 0], h.frames.ee_rot[0, 0]))
    start = float(np.arctan2(self.start_rot[1, 0], self.start_rot[0, 0]))
    return rot_z(yaw - start) @ self.start_rot

  @property
  def opened_angle(self) -> float:
    """Door angle (rad) ST3 has opened: the hand's turn."""
    return abs(self.turn)


def _hold(h, r, cfg, pi):
  return hand_to(h, r, h.frames.ee_pos, h.frames.ee_rot, cfg, pi)
