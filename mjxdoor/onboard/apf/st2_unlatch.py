"""ST2: reach slowly until the wrist feels the handle, grasp, and unlatch it by type.

Phases: ``pregrasp`` (hand ``st2.pregrasp_distance`` in front of the grasp point, facing the
door), ``reach`` (a target creeping along the door normal until the wrist force passes
``st2.contact_force``), ``grasp`` (close the fingers, wait), ``unlatch`` (lever: press the grasp
point down on its arc about the lever's axis; knob: twist about the approach axis; bar:
nothing). Unlatching is the APF controller with high limits on the handle's manipulation axes
(z and roll for a lever, roll for a knob) and low ones elsewhere; it stops when the
manipulation axis' force reaches Ω (a lever), or the counter-torque is past Λ and rising
faster than ``st2.unlatch_stop_stiffness`` against the turn (a knob, whose return spring alone
can pass Λ before the latch is free) — the handle's end stop. A stop before
``st2.unlatch_min_turn`` is a failed unlatch (a stuck or locked handle), and so is a hand that
presses on without ever meeting a stop (nothing held).
"""
from __future__ import annotations

import numpy as np

from mjxdoor.door_types import HandleType
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.grasp_point import Grasp
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, hand_to, rot_z

GRIPPER_OPEN = 0.09  # m
GRIPPER_CLOSED = 0.0
GRASP_PERIODS = 4
EASE_ROLL = 0.08
EASE_LIFT = 0.008
"""After the stop: turn back this far (rad) and, for a lever, lift this much (m)."""
EASE_TIME = 1.0
MAX_PRESS = 0.14
"""Lever: pressing further than this (m) without meeting the stop means nothing is held."""
MAX_TWIST = 1.6
"""Knob: twisting further than this (rad) without meeting the stop means nothing is held."""
YIELDING_CONTACT = 0.5
YIELDING_PERIODS = 3
"""A door that is not latched (a bar) swings away from the palm with less than
``st2.contact_force`` at the handle of a wide leaf (0.8 N at 1.5 m): this fraction of it, held
for this many periods, is contact too."""
STIFFNESS_SPAN = 0.04
"""Knob: the counter-torque's slope is taken over the last this much turn (rad), about two
periods at ``st2.unlatch_rate``: a single period's turn is too small against the wrench's noise."""


def _roll(rot: np.ndarray) -> float:
  """Rotation of the hand about the base's x axis, from its z axis (up at the start)."""
  return float(np.arctan2(-rot[1, 2], rot[2, 2]))


class GraspAndUnlatch:
  def __init__(self, cfg: APFConfig, handle: HandleType, grasp: Grasp, door_yaw_base: float):
    self.cfg, self.handle, self.g = cfg, handle, grasp
    self.rot = rot_z(door_yaw_base)  # hand axes: approach into the door, z up
    self.approach = -grasp.normal / np.linalg.norm(grasp.normal)
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    self.phase, self.t = "pregrasp", 0.0
    self.reach_target = None
    self.yielding = 0  # periods in a row with a light contact force
    self.press = 0.0
    self.turn_start = None
    self.result_turn = 0.0
    self.pushbacks: list[tuple[float, float]] = []  # (turn, counter-torque), knob only

  def _enter(self, phase: str):
    self.phase, self.t = phase, 0.0
    self.pi.reset()

  def __call__(self, r: Readings) -> Step:
    cfg, g = self.cfg, self.g
    h = hand_state(r)
    self.t += cfg.control_dt
    if self.phase == "pregrasp":
      target = g.position - self.approach * cfg.st2.pregrasp_distance
      cmd = hand_to(h, r, target, self.rot, cfg, self.pi)
      err = np.linalg.norm(target - h.frames.ee_pos)
      if err < 0.01 or self.t > 6.0:
        self._enter("reach")
        self.reach_target = h.frames.ee_pos.copy()
      return Step(cmd, gripper=GRIPPER_OPEN)
    if self.phase == "reach":
      self.reach_target = self.reach_target + self.approach * cfg.st2.reach_speed * cfg.control_dt
      cmd = hand_to(h, r, self.reach_target, self.rot, cfg, self.pi,
                    max_linear=2 * cfg.st2.reach_speed)
      force = np.linalg.norm(h.wrench[:3])
      self.yielding = self.yielding + 1 if force > YIELDING_CONTACT * cfg.st2.contact_force else 0
      if force > cfg.st2.contact_force or self.yielding >= YIELDING_PERIODS:
        self._enter("grasp")
        self.hold = h.frames.ee_pos.copy()
        return Step(cmd, note="contact")
      past = (h.frames.ee_pos - g.position) @ self.approach
      if past > cfg.st2.reach_overshoot:
        return Step(cmd, FAILED, f"no contact {past:.3f} m past the estimated grasp point")
      return Step(cmd)
    if self.phase == "grasp":
      cmd = hand_to(h, r, self.hold, self.rot, cfg, self.pi)
      if self.t >= GRASP_PERIODS * cfg.control_dt - 1e-9:
        if self.handle is HandleType.BAR:
          return Step(cmd, DONE, "bar: nothing to unlatch", gripper=GRIPPER_CLOSED)
        self._enter("unlatch")
        self.start_pos, self.start_rot = h.frames.ee_pos.copy(), h.frames.ee_rot.copy()
        self.turn_start = _roll(h.frames.ee_rot)
      return Step(cmd, gripper=GRIPPER_CLOSED)
    if self.phase == "ease":
      cmd = hand_to(h, r, *self.ease, cfg, self.pi)
      if self.t >= EASE_TIME:
        return Step(cmd, DONE, self.note, gripper=GRIPPER_CLOSED)
      return Step(cmd, gripper=GRIPPER_CLOSED)
    return self._unlatch(r, h)

  def _stiffening(self, turn: float, torque: float) -> bool:
    """Whether the knob's counter-torque rose faster than ``st2.unlatch_stop_stiffness``
    over the last ``STIFFNESS_SPAN`` of turn: the end stop, not the return spring."""
    self.pushbacks.append((turn, torque))
    earlier = [p for p in self.pushbacks if turn - p[0] >= STIFFNESS_SPAN]
    if not earlier:
      return False
    t0, q0 = earlier[-1]
    return (torque - q0) / (turn - t0) > self.cfg.st2.unlatch_stop_stiffness

  def _unlatch(self, r: Readings, h) -> Step:
    """Drive a handle-turn target φ forward; the position controller follows it, so a handle
    at its stop builds force until the threshold says so."""
    cfg, g = self.cfg, self.g
    lever = self.handle is HandleType.LEVER
    fb = cfg.feedback
    lim = np.array([fb.force_limit_passive] * 3 + [fb.torque_limit_passive] * 3)
    if lever:
      # Press the grip down (z: the manipulation axis, position-controlled so that the end
      # stop builds force); let it swing in y and roll as the lever turns, with a roll
      # feed-forward from the estimated lever radius — the radius is uncertain, so the
      # hand's y and roll follow the handle rather than a computed arc.
      lim[2] = 2 * cfg.st2.unlatch_force_threshold
      self.press += cfg.st2.unlatch_speed * cfg.control_dt
      target_pos = np.array([self.start_pos[0], h.frames.ee_pos[1], self.start_pos[2] - self.press])
      beta = _roll(h.frames.ee_rot) - self.turn_start
      roll_rate = -g.lever_side * cfg.st2.unlatch_speed / g.lever_radius
    else:
      lim[3] = cfg.st2.unlatch_torque_limit
      self.press += cfg.st2.unlatch_rate * cfg.control_dt
      beta = self.press
      target_pos = self.start_pos
      roll_rate = 0.0
    target_rot = _rot_x(beta) @ self.start_rot
    cmd = hand_to(h, r, target_pos, target_rot, cfg, self.pi, limits=lim,
                  feedforward=np.array([0.0, 0.0, 0.0, roll_rate, 0.0, 0.0]))
    turn = abs(_roll(h.frames.ee_rot) - self.turn_start)
    # What resists the turn: a lift at the lever's grip, a counter-torque at the knob.
    if lever:
      pushback = h.wrench[2]
    else:
      pushback = -np.sign(beta) * h.wrench[3]
    self.pushback = pushback
    threshold = cfg.st2.unlatch_force_threshold if lever else cfg.st2.unlatch_torque_threshold
    self.result_turn = turn
    at_stop = lever or self._stiffening(turn, pushback)  # a knob's spring alone can pass Λ
    if pushback > threshold and at_stop:
      if turn < cfg.st2.unlatch_min_turn:
        return Step(_hold_still(h, r, cfg, self.pi), FAILED,
                    f"handle stopped after {np.degrees(turn):.0f}°: not unlatched",
                    gripper=GRIPPER_CLOSED)
      # Ease off the stop: a hand left pressing on it keeps the grasp strained, which would
      # read as the door turning in ST3.
      back = (g.lever_side if lever else -np.sign(beta)) * EASE_ROLL
      self.ease = (h.frames.ee_pos + np.array([0.0, 0.0, EASE_LIFT if lever else 0.0]),
                   _rot_x(back) @ h.frames.ee_rot)
      self.phase, self.t = "ease", 0.0
      self.note = f"unlatched: handle turned {np.degrees(turn):.0f}° to its stop"
      return Step(_hold_still(h, r, cfg, self.pi), gripper=GRIPPER_CLOSED)
    if not lever and self.press - turn > 0.8:
      return Step(_hold_still(h, r, cfg, self.pi), FAILED,
                  f"handle does not follow (turned {np.degrees(turn):.0f}°, pressure below the threshold)",
                  gripper=GRIPPER_CLOSED)
    if turn > (MAX_PRESS / max(g.lever_radius, 0.05) if lever else MAX_TWIST):
      return Step(cmd, FAILED, "no end stop met: the handle is not held", gripper=GRIPPER_CLOSED)
    if self.t > cfg.st2.unlatch_timeout:
      return Step(cmd, FAILED, f"unlatch timed out after {np.degrees(turn):.0f}°",
                  gripper=GRIPPER_CLOSED)
    return Step(cmd, gripper=GRIPPER_CLOSED)


def _rot_x(a: float) -> np.ndarray:
  c, s = np.cos(a), np.sin(a)
  return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _hold_still(h, r, cfg, pi):
  return hand_to(h, r, h.frames.ee_pos, h.frames.ee_rot, cfg, pi)
