"""ST1: find the handle (class + pose) and bring the base within the arm's reach of it.

Each period's wrist view (depth + the segmentation mask) goes through
``handle_detection.estimate``; the pose is kept in the door frame (odometry), where a closed
door's handle does not move, so the estimate survives the frames in which the handle is out
of view or too close for the camera. The base drives (pure pursuit) to stand
``st1.approach_reach`` in front of the handle, facing the door's normal, with the hand at most
``MAX_HAND_LATERAL`` to the side; meanwhile the arm aligns the hand with the door normal at
the handle's height. With no handle in view the base turns in place to look for one.

A lever's side (which way its tip points from its axis) is voted over every view: one view's
mask that takes a few door pixels for lever can flip it, and a grasp on the wrong side of the
axis presses the lever the wrong way in ST2. Its radius is the median of the agreeing views.

Close in, the handle slides off the image's edge as the base turns to face the door; a mask
cut off by the border has its centroid pulled inward (5 cm on a 1.5 m door's bar, enough for
the hand to miss it in ST2), so such a view replaces only an estimate that was cut off too.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType
from mjxdoor.onboard import handle_detection as hd
from mjxdoor.onboard.apf import arm_model, base_planner
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.grasp_point import Grasp, grasp_point
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step, facing, hand_to, rot_z

MAX_HAND_LATERAL = 0.25
"""Hand offset from the base's centre line while grasping (m); the rest the base absorbs."""
MIN_VIEW_DISTANCE = 0.45
"""Estimates from closer than this (camera to handle, m) are not kept: the mounting-surface
ring leaves the image."""
LATERAL_TOLERANCE = 0.06
"""Sideways error of the approach that is left for the arm to take up (m)."""
PARKED_PERIODS = 10
"""Periods at the right depth and heading but out sideways after which the base counts as
parked: a differential drive cannot move sideways on the spot."""
LATERAL_PARKED_TOLERANCE = 0.10
"""Sideways error accepted once parked (m); beyond it the base backs off and comes in again."""
BACK_OFF_PERIODS = 8
"""Periods of reversing at approach speed before the base comes in again (0.5 m at 0.3 m/s)."""
NEW_VIEWPOINT = (0.02, 0.02)
"""Base motion (m, rad) that makes a view a new one for the class vote: a base standing still
sees the same view again, which is no new evidence."""
SEARCH_RATE = 0.3
"""Turn rate while looking for a handle (rad/s)."""
LEVER_RADIUS_VIEWS = 7
"""The lever radius is the median over this many of the latest views that agree on its side."""


SEARCH_SWEEP = 15
"""Periods of the first turn while looking for a handle (3 s, 0.9 rad at ``SEARCH_RATE``);
then the base sweeps twice as long each way, so that it looks to both sides of where it
started. Turning back only as far as its start, it never looked the other way: a 1.25 m
door's handle, out of view to the right of a base started turned 0.3 rad to the left."""


def search_direction(misses: int) -> float:
  """+1 (left) or −1 (right): the turn after ``misses`` periods without a handle in view,
  sweeping ±``SEARCH_SWEEP`` periods' turn about the start."""
  if misses <= SEARCH_SWEEP:
    return 1.0
  return -1.0 if ((misses - SEARCH_SWEEP - 1) // (2 * SEARCH_SWEEP)) % 2 == 0 else 1.0


def touches_border(mask) -> bool:
  """Whether a handle mask reaches the image's edge (the handle may go on beyond it)."""
  m = np.asarray(mask, bool)
  return bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def _to_door(base_pose, vec, point: bool):
  x, y, yaw = base_pose
  out = rot_z(yaw) @ vec
  return out + np.array([x, y, 0.0]) if point else out


def _to_base(base_pose, vec, point: bool):
  x, y, yaw = base_pose
  v = np.asarray(vec) - (np.array([x, y, 0.0]) if point else 0.0)
  return rot_z(-yaw) @ v


class Approach:
  def __init__(self, cfg: APFConfig, handle: HandleType | None, seed: int = 0):
    # handle None: not classified yet; the caller sets it once a view shows the handle.
    self.cfg, self.handle = cfg, handle
    self.rng = np.random.default_rng(seed)
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    self.grasp_door: Grasp | None = None  # in the door frame
    self.estimate_base: hd.HandleEstimate | None = None
    self.grasp_cut_off = False  # whether grasp_door came from a view cut off by the border
    self.misses = 0
    self.lever_votes: list[tuple[float, float]] = []  # (side in the door frame, radius) per view
    self.class_votes: list[HandleType] = [handle] if handle is not None else []
    self.vote_pose: np.ndarray | None = None
    self.parked = 0  # periods at depth and heading with the sideways error left
    self.backing = 0  # periods of reversing left
    home = arm_model.forward(np.array(rs.HOME_QPOS))
    self.home_pos = home.ee_pos

  def observe(self, r: Readings, view) -> str | None:
    """Fold one wrist view into the estimate; returns why it was not used, if it was not."""
    _, depth, mask, k, base_from_cam = view
    if self.handle is None:
      return "handle class not known yet"
    try:
      est = hd.estimate(depth, mask, k, base_from_cam, rng=self.rng)
    except hd.NoHandle as e:
      return str(e)
    if np.linalg.norm(est.position - base_from_cam[:3, 3]) < MIN_VIEW_DISTANCE:
      return "handle too close to the camera"
    cut_off = touches_border(mask)
    if cut_off and self.grasp_door is not None and not self.grasp_cut_off:
      return "handle cut off by the image border"
    pts = hd.backproject(np.asarray(depth, float), np.asarray(mask, bool), k)
    pts = pts @ base_from_cam[:3, :3].T + base_from_cam[:3, 3]
    g = grasp_point(pts, est.position, est.normal, est.vertical, self.handle)
    pose = r.base_pose
    self.estimate_base = est
    # The side as a direction along the door (door frame y), where every view agrees on it.
    side_door = float(np.sign(_to_door(pose, np.array([0.0, g.lever_side, 0.0]), False)[1]) or 1.0)
    side, radius = self._vote(side_door, g.lever_radius)
    self.grasp_door = Grasp(_to_door(pose, g.position, True), _to_door(pose, g.normal, False),
                            side, radius)
    self.grasp_cut_off = cut_off
    return None

  def vote_class(self, handle: HandleType | None, base_pose=None):
    """One view's handle class (None: no handle seen yet), from the base pose ``base_pose``
    (door frame; None: always a new view). The class used from here on is that of most
    viewpoints so far, the latest on a tie: a far first view may take a knob for a lever
    (1.4 m door, 2.5 m away), the views closer in correct it."""
    if handle is None:
      return
    if base_pose is not None:
      pose = np.asarray(base_pose, float)
      if self.vote_pose is not None and self.class_votes and (
          np.linalg.norm(pose[:2] - self.vote_pose[:2]) < NEW_VIEWPOINT[0]
          and abs(np.angle(np.exp(1j * (pose[2] - self.vote_pose[2])))) < NEW_VIEWPOINT[1]):
        return
      self.vote_pose = pose
    self.class_votes.append(handle)
    counts = {c: self.class_votes.count(c) for c in self.class_votes}
    best = max(counts.values())
    self.handle = next(c for c in reversed(self.class_votes) if counts[c] == best)

  def _vote(self, side: float, radius: float) -> tuple[float, float]:
    """The lever side of most views so far (the latest on a tie) and the median radius of the
    latest views that agree with it."""
    self.lever_votes.append((side, radius))
    total = sum(v for v, _ in self.lever_votes)
    majority = float(np.sign(total)) if total else side
    agreeing = [r for v, r in self.lever_votes if v == majority][-LEVER_RADIUS_VIEWS:]
    return majority, float(np.median(agreeing))

  def grasp_in_base(self, base_pose) -> Grasp:
    """The grasp in the base frame at ``base_pose``; ``lever_side`` there: +1 when the tip lies
    to the base's left of the axis."""
    g = self.grasp_door
    side_base = _to_base(base_pose, np.array([0.0, g.lever_side, 0.0]), False)[1]
    return Grasp(_to_base(base_pose, g.position, True), _to_base(base_pose, g.normal, False),
                 float(np.sign(side_base) or 1.0), g.lever_radius)

  def door_yaw(self) -> float:
    """Heading (door frame) that faces the door: against its normal."""
    n = self.grasp_door.normal
    return float(np.arctan2(-n[1], -n[0]))

  def goal(self) -> np.ndarray:
    """Base position (door frame) in front of the handle."""
    g, yaw = self.grasp_door, self.door_yaw()
    ahead = np.array([np.cos(yaw), np.sin(yaw)])
    left = np.array([-ahead[1], ahead[0]])
    stand = g.position[:2] - self.cfg.st1.approach_reach * ahead
    # Toward the doorway's centre line (y = 0), leaving the hand at most MAX_HAND_LATERAL aside.
    lateral = stand @ left
    return stand - np.clip(lateral, -MAX_HAND_LATERAL, MAX_HAND_LATERAL) * left

  def __call__(self, r: Readings, view) -> Step:
    cfg = self.cfg
    reason = self.observe(r, view) if view is not None else "no view"
    if self.grasp_door is None:
      self.misses += 1
      if self.misses > cfg.st1.detection_retries:
        return Step(_still(r, cfg, self.pi, self.home_pos), FAILED, f"no handle found: {reason}")
      turn = SEARCH_RATE * search_direction(self.misses)
      return Step(_still(r, cfg, self.pi, self.home_pos, base=(0.0, turn)))
    goal, yaw = self.goal(), self.door_yaw()
    pose = r.base_pose
    ahead = np.array([np.cos(yaw), np.sin(yaw)])
    off = goal - pose[:2]
    # A differential drive corrects sideways only while driving, so a small lateral error is
    # accepted (ST2 reaches from wherever the base stands); the depth must be right.
    err = abs(float(off @ ahead))
    lateral = abs(float(off @ np.array([-ahead[1], ahead[0]])))
    yaw_err = abs(float(np.angle(np.exp(1j * (yaw - pose[2])))))
    base = base_planner.drive_to(pose, goal, cfg, final_yaw=yaw, max_v=cfg.st1.approach_speed,
                                deadband=cfg.st1.approach_tolerance / 2)
    if err < cfg.st1.approach_tolerance:
      turn = cfg.base.base_max_omega
      base = (0.0, float(np.clip(cfg.base.heading_gain * (yaw - pose[2]), -turn, turn)))
    at_depth = err < cfg.st1.approach_tolerance and yaw_err < cfg.st1.approach_heading_tolerance
    self.parked = self.parked + 1 if at_depth and lateral >= LATERAL_TOLERANCE else 0
    if self.parked >= PARKED_PERIODS and lateral >= LATERAL_PARKED_TOLERANCE:
      self.backing, self.parked = BACK_OFF_PERIODS, 0  # too far aside: back off, come again
    if self.backing:
      self.backing -= 1
      base = (-cfg.st1.approach_speed, 0.0)
    # The arm aligns: hand at the handle's height, approach axis along the door normal.
    g = self.grasp_in_base(pose)
    target = np.array([self.home_pos[0], self.home_pos[1], g.position[2]])
    cmd = hand_to(hand_state(r), r, target, facing(yaw - pose[2]), cfg, self.pi, base=base,
                  carried=True)
    done = not self.backing and at_depth and (
        lateral < LATERAL_TOLERANCE
        or (self.parked >= PARKED_PERIODS and lateral < LATERAL_PARKED_TOLERANCE))
    return Step(cmd, DONE if done else "running",
                f"handle at {np.round(g.position, 3)} m (base frame)" if done else "")


def _still(r, cfg, pi, home_pos, base=(0.0, 0.0)):
  return hand_to(hand_state(r), r, home_pos, np.eye(3), cfg, pi, base=base, carried=True)
