"""Lining the base up with a push door's doorway from wherever ST4 left it (``staging``)."""
import numpy as np
import pytest

from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf import arm_model, base_planner
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.pass_through import Drive, PassThrough, segment_distance
from mjxdoor.onboard.apf.readings import Readings
from mjxdoor.onboard.apf.subtask import DONE
from mjxdoor.onboard.apf.staging import (LINEAR_ACCELERATION, STAGING_TIME, TURN_ACCELERATION,
                                         Staging, lined_up, needs_squaring, needs_staging,
                                         short_of_doorway)

CFG = APFConfig()
LINE = base_planner.pass_line(+1)


def _drive(staging: Staging, pose, dt: float = CFG.control_dt):
  """Integrate a differential drive under ``staging``; the poses and commands it went through."""
  pose = np.array(pose, float)
  poses, commands = [pose.copy()], []
  for _ in range(int(STAGING_TIME / dt) + 1):
    v, omega = staging(pose)
    if staging.done or staging.failed:
      break
    commands.append((v, omega))
    pose = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), omega])
    poses.append(pose.copy())
  return np.array(poses), np.array(commands)


# Where the guard-trained generalist's ST4 left the base on 0.75 and 1.0 m push doors, and
# a few beyond them (turned either way, either side of the line, further off).
@pytest.mark.parametrize("start", [(-0.21, 0.14, 0.66), (-0.25, -0.09, -0.66),
                                   (-0.01, 0.15, 0.84), (-0.30, -0.11, -0.61),
                                   (-0.40, 0.30, 0.2), (-0.10, -0.25, 1.1), (-0.3, 0.12, 0.0)])
def test_staging_ends_on_the_line_square_to_the_doorway_turning_only_clear_of_the_wall(start):
  staging = Staging(CFG, start, LINE)
  poses, commands = _drive(staging, start)
  assert staging.done, staging.failed
  x, y, yaw = poses[-1]
  assert abs(y - LINE) < 0.015 and abs(yaw) < 0.03 and x <= -CFG.passing.staging_depth + 0.01
  # It never moves toward the wall, and it turns only where the folded arm clears the wall.
  assert poses[:, 0].max() <= start[0] + 1e-9
  turning = np.abs(commands[:, 1]) > 1e-3
  in_place = turning & (np.abs(commands[:, 0]) < 1e-3)
  reach = max(arm_model.HOME_REACH, np.hypot(rs.BASE_LENGTH_FRONT, rs.ROBOT_WIDTH / 2))
  assert in_place.any()
  assert (poses[:-1][in_place, 0] + reach < -rs.WALL_THICKNESS / 2).all()
  # Speeds change within their accelerations (a jerked turn swung the arm: 41 N at the wrist).
  steps = np.abs(np.diff(np.vstack([[0.0, 0.0], commands]), axis=0))
  assert (steps[:, 0] <= LINEAR_ACCELERATION * CFG.control_dt + 1e-9).all()
  assert (steps[:, 1] <= TURN_ACCELERATION * CFG.control_dt + 1e-9).all()


@pytest.mark.parametrize("start", [(-0.31, LINE + 0.04, 0.02), (-0.3, LINE - 0.06, -0.1),
                                   (-0.25, LINE + 0.07, 0.0)])
def test_a_base_a_few_centimetres_off_the_line_steers_onto_it_as_it_backs_out(start):
  """Where the generalist's push of a 0.75 m door left the base (4 cm off, nearly square), and
  further: no turn in place, and shallower than the full manoeuvre's depth, so that it drives
  through sooner, before a closer brings the released leaf back into the lane."""
  staging = Staging(CFG, start, LINE)
  poses, commands = _drive(staging, start)
  assert staging.done, staging.failed
  x, y, yaw = poses[-1]
  assert abs(y - LINE) <= 0.01 and abs(yaw) < 0.03
  assert lined_up(poses[-1], LINE, CFG)
  assert (commands[:, 0] < 0).all()  # backing out all the way: never toward the wall
  assert x > -CFG.passing.staging_depth
  full = Staging(CFG, (start[0], LINE + 0.12, 0.0), LINE)
  assert len(commands) < 0.5 * len(_drive(full, (start[0], LINE + 0.12, 0.0))[1])


def test_staging_gives_up_by_name_on_a_base_that_cannot_back_out_deep_enough():
  staging = Staging(CFG, (-0.1, 0.0, 1.52), LINE)  # side-on: backing out gains no depth
  _drive(staging, (-0.1, 0.0, 1.52))
  assert not staging.done and "backed out" in staging.failed


def test_only_a_push_door_base_short_of_the_doorway_and_off_its_line_stages():
  apf_end = (0.10, LINE + 0.01, 0.0)       # APF's own ST4: between the jambs, on the line
  rl_end = (-0.21, 0.14, 0.66)             # an RL ST4 on a 0.75 m push door
  assert not needs_staging(apf_end, +1, LINE, CFG)
  assert needs_staging(rl_end, +1, LINE, CFG)
  assert not needs_staging(rl_end, -1, LINE, CFG)  # a pull door's leaf stands in the sweep
  assert lined_up((-0.3, LINE, 0.05), LINE, CFG) and not lined_up((-0.3, LINE + 0.03, 0.0), LINE, CFG)


def test_short_of_the_doorway_means_the_axle_short_of_the_walls_far_face():
  far_face = rs.WALL_THICKNESS / 2
  assert short_of_doorway((far_face - 1e-3, 0.0, 0.0))
  assert not short_of_doorway((far_face, 0.0, 0.0))
  # Past the far face, a lined-up base never stages; a turned one squares up in place instead.
  turned_in = (far_face + 0.05, 0.1, CFG.base.max_heading + 0.2)
  assert not needs_staging(turned_in, +1, LINE, CFG) and needs_squaring(turned_in, +1, CFG)
  assert not needs_squaring((far_face - 0.05, 0.1, CFG.base.max_heading + 0.2), +1, CFG)


def test_the_doorway_line_keeps_off_the_hinge_jamb_by_half_the_leaf():
  # ψy = +1: the hinge is on the left (+y); the line lies toward the latch jamb.
  assert base_planner.pass_line(+1) == pytest.approx(-rs.DOOR_THICKNESS / 2)
  assert base_planner.pass_line(-1) == pytest.approx(+rs.DOOR_THICKNESS / 2)


def _readings(pose):
  return Readings(np.array(rs.HOME_QPOS), np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(3),
                  np.array(pose, float), np.zeros(3))


def test_a_turned_base_lets_go_where_it_stands_and_backs_out_before_it_drives():
  turned = _readings((-0.21, 0.14, 0.66))
  assert PassThrough(CFG, turned, psi_x=+1, psi_y=+1).phase == "release"
  assert PassThrough(CFG, turned, psi_x=+1, psi_y=+1).withdraw is not None
  assert PassThrough(CFG, _readings((-0.25, LINE, 0.02)), psi_x=+1, psi_y=+1).phase == "advance"
  assert Drive(CFG, turned, +1, +1).staging is not None
  # Between the jambs already, it squares up in place and keeps its lane.
  inside = Drive(CFG, _readings((0.3, 0.18, 0.9)), +1, +1)
  assert inside.staging is not None and inside.staging.phase == "square"
  assert inside.line_y == pytest.approx(0.18)
  assert Drive(CFG, _readings((0.1, LINE, 0.0)), +1, +1).staging is None


def test_config_refuses_a_staging_depth_where_the_folded_arm_would_sweep_the_wall():
  with pytest.raises(ValueError, match="staging_depth"):
    APFConfig().with_changes({"passing.staging_depth": 0.6})


def test_distance_to_an_open_leaf_is_to_its_nearest_point():
  leaf = ((0.0, 0.37), (-0.75, 0.45))  # a 0.75 m pull door's leaf open past 90°, door frame
  (ax, ay), (bx, by), (px, py) = leaf[0], leaf[1], (-0.4, 0.0)  # in front of the leaf: its line
  assert segment_distance((px, py), leaf) == pytest.approx(
      abs((bx - ax) * (py - ay) - (by - ay) * (px - ax)) / np.hypot(bx - ax, by - ay))
  assert segment_distance((-1.45, 0.45, 0.7), leaf) == pytest.approx(0.70)  # beyond the edge
  assert segment_distance((0.3, 0.37), leaf) == pytest.approx(0.3)  # beyond the hinge
  assert segment_distance((0.0, 0.0), ((0.1, 0.0), (0.1, 0.0))) == pytest.approx(0.1)


def test_a_pull_doors_pass_backs_away_from_the_open_leaf_before_the_arm_folds():
  r = _readings((-1.3, 0.1, 0.7))
  beside = PassThrough(CFG, r, retreat_door=(1.0, 0.0, 0.0), psi_x=-1, psi_y=+1,
                       leaf=((0.0, 0.37), (-0.75, 0.5)))
  plain = PassThrough(CFG, r, retreat_door=(1.0, 0.0, 0.0), psi_x=-1, psi_y=+1)
  for p in (beside, plain):
    while p.phase == "retreat":
      step = p(r)
  assert beside.phase == "back_away" and plain.phase == "clear"
  step = beside(r)
  assert step.command.v < 0 and step.command.omega == 0.0  # straight back
  far = _readings((-1.9, -0.2, 0.7))  # the axle 1.35 m from the leaf's edge: clear
  beside(far)
  assert beside.phase == "clear"


def test_a_push_doors_pass_drives_until_the_base_is_past_the_leafs_free_edge():
  from mjxdoor.onboard.apf.pass_through import LEAF_CLEARANCE, clear_of_leaf
  held = np.array([0.83, 0.39, 1.0])  # the handle of a 0.9 m door held open at 90°
  edge = held[0] + rs.HANDLE_BACKSET
  assert clear_of_leaf(CFG, held, +1) == pytest.approx(edge + rs.BASE_LENGTH_REAR
                                                       + LEAF_CLEARANCE)
  assert clear_of_leaf(CFG, held, +1) > CFG.passing.pass_distance
  # A pull door's leaf stands on the robot's side, and a pushed leaf was not held: as before.
  assert clear_of_leaf(CFG, held, -1) == CFG.passing.pass_distance
  assert clear_of_leaf(CFG, held, +1, held=False) == CFG.passing.pass_distance
  assert clear_of_leaf(CFG, np.array([0.1, 0.3, 1.0]), +1) == CFG.passing.pass_distance
  drive = Drive(CFG, _readings((1.0, LINE, 0.0)), +1, +1, until=1.5)
  assert drive(_readings((1.0, LINE, 0.0))).status != DONE
  assert drive(_readings((1.51, LINE, 0.0))).status == DONE


def _holding(pose, hand_door=(0.83, 0.39, 1.0)):
  """A PassThrough whose hand holds a push door's handle at ``hand_door`` (door frame)."""
  r = _readings(pose)
  p = PassThrough(CFG, r, psi_x=+1, psi_y=+1)
  p.hold_pos = np.array(hand_door, float)
  p.drive_until = 1.4
  return p, r


def test_a_base_left_turned_squares_up_in_place_holding_the_door_before_it_moves_in():
  p, r = _holding((-0.08, -0.04, 0.25))  # where the shipped policy left a 0.9 m door
  assert p.phase == "advance"
  for _ in range(3):
    step = p(r)
  assert p.phase == "advance"  # not let go: a closer shuts a door released here
  assert step.command.v == pytest.approx(0.0, abs=1e-9) and step.command.omega < 0.0
  # Square, off the line, its front already between the jambs (the shipped policy left it
  # 7 cm to the latch side, the front 12 cm in): it moves in, steering onto the line.
  p, r = _holding((-0.03, LINE - 0.07, 0.04))
  step = p(r)
  assert step.command.v > 0.0 and step.command.omega > 0.0  # toward the line, at +y
  # Its front short of the wall's face, it stays: a corner could meet the jamb.
  p, r = _holding((-0.3, LINE - 0.07, 0.0))
  assert p(r).command.v == pytest.approx(0.0, abs=1e-9)


def test_the_base_stopped_within_the_planners_deadband_ends_the_advance_at_once():
  from mjxdoor.onboard.apf.readings import hand_state
  p, r = _holding((0.0, LINE, 0.0))
  goal = p.hold_pos[0] - hand_state(r).frames.arm_base[0] - CFG.base.reach_min
  p, r = _holding((goal - 0.9 * base_planner.DEADBAND, LINE, 0.0))
  p(r)
  assert p.phase == "release"  # it used to wait out ADVANCE_TIME (6 s) there


def test_the_base_drives_on_through_while_the_arm_folds_on_a_push_door():
  p, r = _holding((0.24, LINE, 0.0))
  p._next("clear")
  assert p(r).command.v > 0.0
  p._next("home")
  assert p(r).command.v > 0.0
  past = _readings((1.41, LINE, 0.0))
  assert p(past).command.v == pytest.approx(0.0, abs=1e-9)
  # Short of the doorway and off its line, it waits for ``Drive`` to line it up.
  p, _ = _holding((-0.2, LINE + 0.1, 0.0))
  p._next("home")
  assert p(_readings((-0.2, LINE + 0.1, 0.0))).command.v == 0.0


def test_on_a_push_door_the_hand_swings_the_leaf_on_about_its_hinge_before_letting_go():
  """A push door held at 75° (a 1.5 m leaf APF's ST4 left stalled there): the hold pose
  turns about the estimated hinge at WIDEN_SPEED, the grasp keeping its distance from the
  hinge, and the hand lets go only once it has turned the leaf to WIDEN_ANGLE."""
  from mjxdoor.onboard.apf import pass_through as pt
  from mjxdoor.onboard.apf.door_arc import DoorArc
  from mjxdoor.onboard.apf.readings import hand_state
  r = _readings((0.0, LINE, 0.0))
  h = hand_state(r)
  hinge = np.array([rs.DOOR_THICKNESS / 2, 0.75])
  closed = hinge + np.array([0.0, -1.4])  # the grasp point, the door closed
  arc = DoorArc.start(+1, +1, np.r_[closed, h.pos_door[2]], h.rot_door, (-1.0, 0.0, 0.0), 0.8)
  held = arc.angle(h.rot_door)
  p = PassThrough(CFG, r, psi_x=+1, psi_y=+1, arc=arc, angle=held)
  # ``DoorArc.hinge`` from where the hand is now and its turn; put it where the test says.
  p.hinge, p.swing_to = hinge, pt.WIDEN_ANGLE - np.radians(75.0)
  p.held_pos = np.r_[hinge + 1.4 * np.array([np.sin(1.31), -np.cos(1.31)]), 1.0]
  p(r)
  assert p.swing == pytest.approx(pt.WIDEN_SPEED * CFG.control_dt)
  pos, rot = p._swung(0.2)
  assert np.linalg.norm(pos[:2] - hinge) == pytest.approx(1.4)
  turned = np.arctan2(*(pos[:2] - hinge)[::-1]) - np.arctan2(*(p.held_pos[:2] - hinge)[::-1])
  assert turned == pytest.approx(0.2)  # counter-clockwise, as a Push-CCW leaf opens
  assert arc.angle(rot) - arc.angle(p.held_rot) == pytest.approx(0.2)
  assert not p._widened(h)  # the hand has not turned: it holds on
  from types import SimpleNamespace
  assert p._widened(SimpleNamespace(rot_door=p._swung(p.swing_to)[1]))  # turned: it may let go
  assert p.phase == "advance"
  assert PassThrough(CFG, r, psi_x=+1, psi_y=+1, arc=arc, angle=1.7).hinge is None  # wide already
  assert PassThrough(CFG, r, psi_x=-1, psi_y=+1, arc=arc, angle=1.0).hinge is None  # a pull door


def test_letting_go_the_hand_backs_off_at_the_targets_speed_and_waits_until_it_has():
  """The back-off's target speed is fed forward (on the pose gain alone the hand lagged
  10 cm behind it and had backed off 3 cm when the base drove on, dragging the fingers along
  the lever); the arm folds only once the hand has backed off, or after RETREAT_TIMEOUT."""
  from mjxdoor.onboard.apf import pass_through as pt
  from mjxdoor.onboard.apf.readings import hand_state
  r = _readings((0.0, LINE, 0.0))
  p = PassThrough(CFG, r, psi_x=+1, psi_y=+1)
  p._next("retreat")
  away = hand_state(r).frames.ee_rot[:, 0]  # the approach axis, base frame (the base at yaw 0)
  step = p(r)
  backing = -step.command.hand_twist[:3] @ away
  assert backing >= pt.RETREAT / pt.RETREAT_TIME  # the target's own speed, at least
  for _ in range(int(round(pt.RETREAT_TIME / CFG.control_dt)) + 1):
    p(r)  # the hand has not moved (the same readings): it has not backed off
  assert p.phase == "retreat"
  while p.phase == "retreat" and p.t < pt.RETREAT_TIMEOUT + CFG.control_dt:
    p(r)
  assert p.phase == "clear" and p.t == 0.0


def _scan(points):
  """A full-turn LiDAR scan (base frame, from the LiDAR) whose beams end on ``points`` (x, y);
  the rest see nothing."""
  from mjxdoor.sim.robot import LIDAR_ANGLES
  ranges = np.full(LIDAR_ANGLES.size, np.inf)
  for x, y in points:
    i = int(np.argmin(np.abs(np.angle(np.exp(1j * (LIDAR_ANGLES - np.arctan2(y, x)))))))
    ranges[i] = min(ranges[i], np.hypot(x, y))
  return ranges, LIDAR_ANGLES.copy()


def _leaf_across(ahead: float):
  """A shut leaf standing square across the lane ``ahead`` m in front of the LiDAR."""
  return [(ahead, y) for y in np.linspace(-0.6, 0.6, 400)]


def test_clear_ahead_counts_only_a_lane_full_of_returns():
  from mjxdoor.onboard import lidar
  ranges, angles = _scan(_leaf_across(1.2))
  assert lidar.clear_ahead(ranges, angles, 0.28, 10) == pytest.approx(1.2, abs=0.01)
  # A doorway's jambs beside the lane, one stray beam in it, a wall behind the robot: clear.
  beside = [(0.4, s * 0.375) for s in (-1, 1)] + [(0.9, 0.05), (-1.0, 0.0)]
  assert lidar.clear_ahead(*_scan(beside), 0.28, 10) == np.inf


def test_driving_on_stops_short_of_a_leaf_across_the_doorway_and_says_so():
  from mjxdoor.onboard.apf.pass_through import STOP_MARGIN
  gripper_to_lidar = arm_model.HOME_REACH - rs.LIDAR_XYZ[0]

  def facing_the_wall(ahead, speed=0.0):
    """Readings of a base on the line whose LiDAR stands ``ahead`` m before the wall plane."""
    pose = np.array([-(rs.LIDAR_XYZ[0] + ahead), LINE, 0.0])
    return Readings(np.array(rs.HOME_QPOS), np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(3),
                    pose, np.array([speed, 0.0, 0.0]))

  near = gripper_to_lidar + STOP_MARGIN - 0.05
  for psi_x in (+1, -1):
    r = facing_the_wall(gripper_to_lidar + 2.0)
    drive = Drive(CFG, r, psi_x, +1)
    assert drive(r, _scan(_leaf_across(gripper_to_lidar + 2.0))).command.v > 0.0
    stop = drive(facing_the_wall(near), _scan(_leaf_across(near)))
    assert stop.status == "failed" and "blocked" in stop.note
    assert stop.command.v == 0.0 and stop.command.omega == 0.0
  # A leaf face along the lane's left edge, as near: blocking straight ahead, clear of the
  # lane bent by the right turn the planner commands back onto the line.
  from mjxdoor.onboard import lidar
  face = [(x, 0.26) for x in np.linspace(near - 0.1, near + 0.6, 60)]
  ranges, angles = _scan(face)
  assert lidar.clear_ahead(ranges, angles, 0.28, 10) < near + 0.1
  assert lidar.clear_ahead(ranges, angles, 0.28, 10, curvature=-1.0) == np.inf
  turned = _readings((-1.2, LINE + 0.3, 0.33))
  steering = Drive(CFG, turned, -1, +1)
  assert steering(turned, (ranges, angles)).status != "failed"
  # At speed it stops sooner: it needs room to brake (0.29 m from 0.8 m/s, 0.15 m from the
  # 0.5 m/s a standing base reaches in one period).
  gap = gripper_to_lidar + STOP_MARGIN + 0.22
  assert drive(facing_the_wall(gap, speed=0.8), _scan(_leaf_across(gap))).status == "failed"
  assert drive(facing_the_wall(gap), _scan(_leaf_across(gap))).status != "failed"
