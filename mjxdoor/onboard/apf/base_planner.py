"""Where the base goes while the hand holds the door: the workspace checker's goal.

In the door frame (the wall is x = 0, the doorway centred on y = 0, the robot starts at
x < 0): the base steers for the doorway's centre line at the depth that keeps the hand in the
middle of its reach band, never deeper than the leaf and the jambs allow. A push door's leaf
swings away, so the base may follow it into the doorway once centred; a pull door's leaf
sweeps toward the robot, so the base's front must stay behind it. Turn, drive, turn — a
differential drive cannot move sideways.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard import spatial
from mjxdoor.onboard.apf.config import APFConfig

HALF_WIDTH = rs.ROBOT_WIDTH / 2
NEARLY_OPEN = 1.3
"""Push-door angle (rad) from which the base's front may enter the wall's thickness."""
BETWEEN_JAMBS = -0.01
"""How far that is (m, the wall spans x ∈ ±WALL_THICKNESS/2)."""
DEADBAND = 0.04
"""Depth error (m) the base leaves alone: chasing less makes it chatter."""
PUSH_FOLLOW_DEPTH = 0.6
"""Furthest x (m) the base's front edge follows a push door's leaf into the doorway."""


def pass_line(psi_y: int) -> float:
  """The y (door frame) of the line the base drives through the doorway on. Open past about
  90°, the leaf's thickness stands into the doorway from the hinge jamb (at y = ψy·w/2), so
  the free gap is centred DOOR_THICKNESS/2 toward the latch jamb: on a 0.75 m door that is
  half the base's clearance, and a base 1 cm to the hinge side of the centre line touched
  the leaf."""
  return -float(psi_y) * rs.DOOR_THICKNESS / 2


def front_limit(width: float, angle: float, psi_x: int, margin: float) -> float:
  """Furthest x (door frame) the base's front edge may reach without meeting leaf or jambs."""
  wall_face = -rs.WALL_THICKNESS / 2 - margin
  gap = width / 2 - HALF_WIDTH - margin - rs.DOOR_THICKNESS  # base edge to hinge-side leaf
  a = float(np.clip(angle, 0.0, 1.5))
  if psi_x > 0:
    # The leaf, hinged at the far jamb, leaves the base's strip open up to x ≈ gap·tan θ.
    if gap <= 0:
      return wall_face
    return float(np.clip(gap * np.tan(a), wall_face, PUSH_FOLLOW_DEPTH)) if angle > 0.05 else wall_face
  # Pull: while the leaf still crosses the base's strip, stay behind its nearest point.
  if a < 0.02:
    return wall_face
  if width * np.cos(a) > max(gap, 0.0):
    strip_far = width / 2 + HALF_WIDTH + margin
    return min(-min(width * np.sin(a), strip_far * np.tan(a)) - margin, wall_face)
  return wall_face


def drive_to(base_pose, goal_xy, cfg: APFConfig, final_yaw: float = 0.0,
             max_v: float | None = None, deadband: float = DEADBAND,
             max_omega: float | None = None) -> tuple[float, float]:
  """(v, ω) toward ``goal_xy`` in the door frame by pure pursuit along x: the base drives
  (ahead or back) to the goal's depth and steers toward its line on the way, its heading
  kept within ``base.max_heading`` of ``final_yaw`` so the arm, holding the door, is never swung
  into a jamb. A differential drive corrects sideways only while it moves."""
  b = cfg.base
  x, y, yaw = base_pose
  dx, dy = goal_xy[0] - x, goal_xy[1] - y
  moving = abs(dx) > deadband
  steer = np.arctan2(dy, b.lookahead) if moving else 0.0
  heading = final_yaw + np.clip(steer if dx >= 0 else -steer, -b.max_heading, b.max_heading)
  err = float(spatial.wrap_angle(heading - yaw))
  turn_cap = b.base_max_omega if max_omega is None else max_omega
  omega = float(np.clip(b.heading_gain * err, -turn_cap, turn_cap))
  along = np.cos(yaw - final_yaw)
  v = b.base_gain * dx / max(along, 0.3) if moving else 0.0
  cap = b.base_max_v if max_v is None else max_v
  return float(np.clip(v, -cap, cap)), omega


def hold_door_goal(base_pose, hand_xy, arm_base_ahead: float, width: float, angle: float,
                   psi_x: int, cfg: APFConfig) -> np.ndarray:
  """The base goal (x, y) while opening: on the centre line, the hand mid-band ahead."""
  b = cfg.base
  reach_mid = 0.5 * (b.reach_min + b.reach_max)
  x_reach = hand_xy[0] - arm_base_ahead - reach_mid
  x_front = front_limit(width, angle, psi_x, b.side_margin) - rs.BASE_LENGTH_FRONT
  gap = width / 2 - HALF_WIDTH - b.side_margin - rs.DOOR_THICKNESS
  centred = abs(base_pose[1]) < max(gap, 0) + 0.02
  # Turning sweeps the front corners ahead of the front edge: keep clear until centred.
  if not (centred and abs(base_pose[2]) < 0.1):
    x_front -= 0.12
  if (psi_x > 0 and angle > NEARLY_OPEN and abs(base_pose[2]) < 0.06
      and abs(base_pose[1]) < width / 2 - HALF_WIDTH - 0.01):
    # A narrow door leaves no room beside the leaf; nearly open, the centred base may put its
    # front between the jambs (inside the wall's thickness, where no leaf is) to lend reach.
    x_front = max(x_front, BETWEEN_JAMBS - rs.BASE_LENGTH_FRONT)
  return np.array([min(x_reach, x_front), 0.0])
