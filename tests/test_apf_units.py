"""APF building blocks (numpy, no simulator): config validation, IK, force feedback, the arc
estimate, sensor faults, numpy-only import, back-projection."""
import subprocess
import sys

import numpy as np
import pytest

from mjxdoor.onboard import handle_detection as hd
from mjxdoor.onboard.apf import arm_model, ik, workspace
from mjxdoor.onboard.apf.config import APFConfig, UnlatchConfig
from mjxdoor.onboard.apf.door_arc import DoorArc, fit_circle
from mjxdoor.onboard.apf.force_feedback import ForcePI, excess
from mjxdoor.onboard.apf.pull_then_push import PullThenPush
from mjxdoor.onboard.apf.readings import Readings, fault

DT = 0.2
READY = np.array([0.3, 0.6, 3.0, -1.6, 0.2, 1.0, 1.5])  # a posture away from singularities


@pytest.mark.parametrize("change, match", [
    ({"feedback.kp_force": -0.1}, "kp_force"), ({"control_dt": float("nan")}, "control_dt"),
    ({"base.reach_min": 0.9}, "reach_min"), ({"safety.hard_force_limit": 500.0}, "sensor"),
    ({"st1.detection_retries": True}, "number"), ({"st1.detection_retries": 7.5}, "integer"),
    ({"arm.joint_velocity_scale": 1.5}, "fraction"),
    ({"feedback.force_limit_passive": 50.0}, "passive"),
    ({"base.hold_max_omega": 0.8}, "hold_max_omega"), ({"st4.around_reach": 0.85}, "around_reach"),
    ({"guard.rl_pull_handover": 1}, "rl_pull_handover must be True or False"),
    ({"st1.detection_retry": 5}, "st1 has approach_speed, .*detection_retries"),
    ({"stage1.detection_retries": 5}, "group 'stage1'.*one of st1, st2"),
    ({"detection_retries": 5}, "GROUP.KNOB"),
    ({"st1": 5}, "st1 is a group.*ApproachConfig")])
def test_config_rejects_bad_values(change, match):
  with pytest.raises(ValueError, match=match):
    APFConfig().with_changes(change)


def test_config_changes_by_dotted_name_leave_the_rest_as_it_was():
  cfg = APFConfig().with_changes({"st1.detection_retries": 5, "guard.rl_pull_handover": False,
                                  "st1.approach_speed": 0.2, "control_dt": 0.1})
  assert (cfg.st1.detection_retries, cfg.st1.approach_speed) == (5, 0.2)
  assert cfg.guard.rl_pull_handover is False and cfg.control_dt == 0.1
  assert cfg.st2 == APFConfig().st2 and cfg.guard.rl_guard_force == APFConfig().guard.rl_guard_force
  assert APFConfig().with_changes({}) == APFConfig()
  assert APFConfig().with_changes({"st1": {"detection_retries": 5}}).st1.detection_retries == 5
  assert APFConfig.knob_types()["guard.rl_pull_handover"] == "bool"
  # A group validates itself when built alone too.
  with pytest.raises(ValueError, match="UnlatchConfig.contact_force"):
    UnlatchConfig(contact_force=0.0)


def test_a_hand_target_out_of_reach_at_the_bases_side_turns_the_base_toward_it():
  arm = np.zeros(3)
  left, right = np.array([0.3, 0.9, 0.9]), np.array([0.3, -0.9, 0.9])  # beyond μ_max = 0.8
  assert workspace.reach_turn(left, arm, 0.8, 2.0, 0.25) == pytest.approx(0.25)  # capped
  assert workspace.reach_turn(right, arm, 0.8, 2.0, 0.25) == pytest.approx(-0.25)
  slightly = np.array([0.85, 0.05, 0.9])  # just out of reach, nearly ahead: a gentle turn
  assert workspace.reach_turn(slightly, arm, 0.8, 2.0, 0.25) == pytest.approx(
      2.0 * np.arctan2(0.05, 0.85))
  assert workspace.reach_turn(np.array([0.2, 0.5, 0.9]), arm, 0.8, 2.0, 0.25) == 0.0  # in reach
  # Driving along the heading alone barely helps with a target at the side.
  assert abs(workspace.reach_speed(left, arm, 0.4, 0.8, 1.2)) < 0.1


def test_config_limits_are_high_on_manipulation_axes():
  lim = APFConfig().feedback.wrench_limits
  assert lim[0] == lim[1] > lim[2] and lim[5] > lim[3] == lim[4]


def test_ik_tracks_a_commanded_twist():
  twist = np.array([0.05, -0.03, 0.02, 0.0, 0.1, -0.1])
  f = arm_model.forward(READY)
  qd = ik.solve(f.jacobian, twist, READY, DT, damping=0.01, limit_margin=0.05)
  np.testing.assert_allclose(f.jacobian @ qd, twist, atol=2e-3)
  # Integrated over a short time the hand really moves by the twist (the Jacobian is right).
  after = arm_model.forward(READY + qd * 0.01)
  np.testing.assert_allclose((after.ee_pos - f.ee_pos) / 0.01, twist[:3], atol=5e-3)


def test_ik_respects_velocity_limits_and_keeps_direction():
  f = arm_model.forward(READY)
  twist = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # far beyond what the joints can give
  qd = ik.solve(f.jacobian, twist, READY, DT, damping=0.01, limit_margin=0.05, velocity_scale=0.5)
  assert np.all(np.abs(qd) <= 0.5 * arm_model.MAX_VELOCITY + 1e-9)
  achieved = f.jacobian @ qd
  assert achieved[0] > 0.05 and np.linalg.norm(achieved[1:3]) < 0.1 * achieved[0]


def test_ik_never_drives_a_joint_past_its_limit():
  q = READY.copy()
  q[3] = arm_model.UPPER[3] - 0.06  # joint 4 nearly at its limit (margin 0.05)
  f = arm_model.forward(q)
  rng = np.random.default_rng(0)
  for _ in range(50):
    twist = rng.normal(size=6) * [0.2, 0.2, 0.2, 0.5, 0.5, 0.5]
    qd = ik.solve(f.jacobian, twist, q, DT, damping=0.02, limit_margin=0.05)
    nxt = q + qd * DT
    finite = np.isfinite(arm_model.UPPER)
    assert np.all(nxt[finite] <= arm_model.UPPER[finite] - 0.05 + 1e-9)
    assert np.all(nxt[finite] >= arm_model.LOWER[finite] + 0.05 - 1e-9)


def test_force_feedback_acts_only_beyond_the_limit_and_yields_to_the_push():
  lim = APFConfig().feedback.wrench_limits
  np.testing.assert_array_equal(excess(0.9 * lim, lim), 0.0)
  pi = ForcePI(*APFConfig().feedback.gains, 30.0)
  assert np.all(pi(0.5 * lim, lim, DT) == 0.0)
  push = np.array([-40.0, 0, 0, 0, 0, 0])  # the world pushes the hand back along −x
  v1, v2 = pi(push, lim, DT), pi(push, lim, DT)
  assert v1[0] < 0 and v2[0] < v1[0]  # it yields, and more as the excess persists (the I term)
  assert np.all(v1[1:] == 0.0)


def test_door_arc_recovers_hinge_and_angle_from_a_rigid_rotation():
  hinge = np.array([0.02, 0.45])
  p0 = np.array([-0.1, -0.32, 1.0])
  rot0 = np.eye(3)
  arc = DoorArc.start(1, 1, p0, rot0, (1.0, 0.0, 0.0), 0.8)
  for theta in (0.3, 0.9, 1.4):
    c, s = np.cos(theta), np.sin(theta)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    p = np.r_[hinge + rz[:2, :2] @ (p0[:2] - hinge), 1.0]
    # The handle also turns in the hand about the door normal (a pressed lever springing back).
    roll = np.array([[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)], [0, np.sin(0.5), np.cos(0.5)]])
    assert arc.angle(rz @ roll) == pytest.approx(theta, abs=1e-9)
    np.testing.assert_allclose(arc.hinge(p, theta), hinge, atol=1e-9)


def test_door_arc_takes_hinge_and_angle_from_the_path_when_the_hand_yaws_behind_the_leaf():
  # A pull-CW 1.4 m knob door (hinge at y = +0.7): the leaf turns clockwise; the hand on the
  # round knob lags it in yaw by 12 % of the angle, as measured in the C simulation.
  hinge, p0 = np.array([-0.02, 0.70]), np.array([-0.108, -0.609, 1.0])
  arc = DoorArc.start(-1, 1, p0, np.eye(3), (1.0, 0.0, 0.0), 0.8)
  rng = np.random.default_rng(0)
  thetas = np.linspace(0.0, np.radians(59.0), 45)
  rot = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
  path = np.array([hinge + rot(-t) @ (p0[:2] - hinge) for t in thetas])
  path[1:] += rng.normal(0.0, 0.001, path[1:].shape)  # millimetre noise in the readings
  lagged = 0.88 * thetas[-1]
  off = np.linalg.norm(arc.hinge(path[-1], lagged) - hinge)
  centre, angle = arc.fit_path(path)
  assert off > 0.08  # the hinge from the hand's turn is a hand's width away
  assert np.linalg.norm(centre - hinge) < 0.01 and angle == pytest.approx(thetas[-1], abs=0.01)
  # A path too short, off any circle, or of an implausible radius gives no fit.
  assert arc.fit_path(path[:10]) is None  # 12 degrees
  bumpy = path.copy()
  bumpy[::2] += 0.03
  assert arc.fit_path(bumpy) is None
  assert arc.fit_path(hinge + 3.0 * (path - hinge)) is None
  assert fit_circle(np.c_[np.linspace(0, 1, 5), np.linspace(0, 2, 5)]) is None  # a line
  assert fit_circle(path[:2]) is None
  assert fit_circle(np.c_[np.linspace(0, 1, 5), np.full(5, 0.3)], 0.0) is None  # one y
  assert fit_circle(path[:1], -0.02) is None


# Grasp-point paths recorded in the C simulation while the guard-trained policy pulled, the
# grip sliding along the lever: on the 1.5 m Pull-CW door (hinge at (-0.02, 0.75)) 2 cm
# toward the hinge and back, to 0.80 rad; on the 1.25 m Pull-CCW door (hinge at
# (-0.02, -0.625)) 2 cm toward the hinge, to 0.78 rad.
SLID_THERE_AND_BACK = np.array([
    [-0.109, -0.62], [-0.215, -0.607], [-0.249, -0.602], [-0.303, -0.589], [-0.352, -0.576],
    [-0.388, -0.565], [-0.419, -0.552], [-0.452, -0.538], [-0.489, -0.522], [-0.53, -0.504],
    [-0.575, -0.484], [-0.621, -0.461], [-0.668, -0.436], [-0.716, -0.41], [-0.763, -0.383],
    [-0.807, -0.356], [-0.851, -0.325], [-0.894, -0.293], [-0.94, -0.255], [-0.978, -0.224],
    [-1.02, -0.185], [-1.065, -0.139]])
SLID_INWARD = np.array([
    [-0.111, 0.495], [-0.214, 0.48], [-0.248, 0.472], [-0.303, 0.456], [-0.357, 0.438],
    [-0.411, 0.417], [-0.462, 0.392], [-0.513, 0.367], [-0.565, 0.339], [-0.612, 0.31],
    [-0.659, 0.279], [-0.699, 0.249], [-0.738, 0.217], [-0.777, 0.18], [-0.817, 0.139],
    [-0.856, 0.093]])


def test_the_hinge_fit_puts_the_leaf_edge_no_nearer_than_it_is_when_the_grip_slid():
  # There and back: the free centre lands a third of a metre off (and is refused, its radius
  # beyond any door's); the centre held on the hinge line is right.
  arc = DoorArc.start(-1, 1, np.r_[SLID_THERE_AND_BACK[0], 0.9], np.eye(3), (1.0, 0.0, 0.0), 0.8)
  hinge = np.array([-0.02, 0.75])
  assert arc.hinge_x == pytest.approx(hinge[0])
  assert np.linalg.norm(fit_circle(SLID_THERE_AND_BACK)[0] - hinge) > 0.3
  centre, angle = arc.fit_path(SLID_THERE_AND_BACK)
  assert np.linalg.norm(centre - hinge) < 0.01 and angle == pytest.approx(0.80, abs=0.01)
  # Inward: the held centre comes 5 cm short of the hinge's side (a leaf 10 cm too narrow,
  # whose edge the hand would try to go round through the leaf); the free one is taken.
  arc = DoorArc.start(-1, -1, np.r_[SLID_INWARD[0], 0.9], np.eye(3), (1.0, 0.0, 0.0), 0.8)
  hinge_y = -0.625
  assert -fit_circle(SLID_INWARD, arc.hinge_x)[0][1] < -hinge_y - 0.04
  centre, angle = arc.fit_path(SLID_INWARD)
  assert -centre[1] > -hinge_y - 0.01 and angle == pytest.approx(0.78, abs=0.05)


def _pushing(cfg, felt):
  """A Pull-CW 0.9 m door's PullThenPush in its push phase, its angle estimate at the goal."""
  opener = PullThenPush(cfg, -1, 1)
  opener.begin(_readings())
  opener.phase, opener.release_angle, opener.hinge = "push", 0.9, np.array([-0.02, 0.45])
  opener.width, opener.edge, opener.along, opener.push_angle = 0.9, 0.89, 0.77, 0.9
  opener.angle, opener.felt = cfg.st4.open_target_angle, felt
  return opener


def test_a_pull_doors_push_that_never_met_the_leaf_fails_rather_than_passing():
  cfg = APFConfig()
  blind = _pushing(cfg, felt=False).step(_readings())
  assert blind.status == "failed" and "never met the leaf" in blind.note
  assert _pushing(cfg, felt=True).step(_readings()).status == "done"
  touched = _pushing(cfg, felt=False)
  touched.step(_readings(force=np.array([cfg.st2.contact_force + 5.0, 0.0, 0.0])))
  assert touched.felt


def _readings(**change):
  base = dict(q=READY, qd=np.zeros(7), effort=np.zeros(7), force=np.zeros(3), torque=np.zeros(3),
              base_pose=np.zeros(3), base_vel=np.zeros(3))
  base.update(change)
  return Readings(**base)


def test_faults_name_the_reason():
  cfg = APFConfig()
  assert fault(_readings(), cfg) is None
  saturated = np.array([0.0, cfg.safety.sensor_force_range, 0.0])
  assert "saturated" in fault(_readings(force=saturated), cfg)
  assert "non-finite" in fault(_readings(torque=np.array([np.nan, 0, 0])), cfg)
  assert "non-finite q" in fault(_readings(q=np.full(7, np.inf)), cfg)
  assert "hard force limit" in fault(_readings(force=np.array([0.0, 0.0, 95.0])), cfg)
  assert "hard torque limit" in fault(_readings(torque=np.array([16.0, 0, 0])), cfg)
  # The monitor watches the sensor's stream: a jolt between two readings stops it too.
  assert "hard force limit: 120.0 N" in fault(_readings(peak_force=120.0), cfg)
  assert "hard torque limit" in fault(_readings(peak_torque=20.0), cfg)
  assert fault(_readings(peak_force=cfg.safety.hard_force_limit - 1.0), cfg) is None


def test_backprojection_inverts_projection():
  k = hd.Intrinsics.from_fovy(58.0, 320, 240)
  rng = np.random.default_rng(3)
  flat = np.sort(rng.choice(240 * 320, 50, replace=False))  # row-major, as np.nonzero returns
  rows, cols = flat // 320, flat % 320
  z = rng.uniform(0.5, 3.0, 50)
  # Camera points (x right, y up, looking along −z) through the pinhole model onto the pixels...
  pts = np.stack([(cols + 0.5 - k.cx) * z / k.fx, -(rows + 0.5 - k.cy) * z / k.fy, -z], 1)
  depth = np.full((240, 320), np.nan)
  mask = np.zeros((240, 320), bool)
  depth[rows, cols], mask[rows, cols] = z, True
  np.testing.assert_allclose(k.fx * pts[:, 0] / -pts[:, 2] + k.cx - 0.5, cols, atol=1e-9)
  np.testing.assert_allclose(k.cy - 0.5 - k.fy * pts[:, 1] / -pts[:, 2], rows, atol=1e-9)
  # ... and back: the same points.
  np.testing.assert_allclose(hd.backproject(depth, mask, k), pts, atol=1e-12)


def test_apf_imports_with_numpy_alone():
  code = ("import sys\n"
          "for m in ('jax', 'flax', 'brax', 'mujoco', 'mujoco.mjx'):\n"
          "  sys.modules[m] = None\n"
          "from mjxdoor.onboard.apf import task, opener, st1_approach, st2_unlatch, st3_explore\n"
          "print('ok')\n")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "ok"


def test_joint_error_never_takes_a_limited_joint_through_its_stop():
  q = np.array([3.0, 0.0, 3.0, 2.5, 0.0, 0.0, 0.0])
  target = np.array([-3.0, 0.0, -3.0, -2.27, 0.0, 0.0, 0.0])
  err = arm_model.joint_error(target, q)
  assert err[0] == pytest.approx(2 * np.pi - 6.0)  # continuous joint 1: the short way, via ±π
  assert err[3] == pytest.approx(-4.77)  # joint 4 (±2.57): back the long way, not via ±π


def test_lever_side_is_voted_over_views_and_converted_per_base_pose():
  from mjxdoor.door_types import HandleType
  from mjxdoor.onboard.apf.grasp_point import Grasp
  from mjxdoor.onboard.apf.st1_approach import Approach
  st1 = Approach(APFConfig(), HandleType.LEVER)
  # Many views see the tip toward −y of the door; one late view's mask flips it.
  for radius in (0.07, 0.09, 0.08):
    st1._vote(-1.0, radius)  # pylint: disable=protected-access
  side, radius = st1._vote(1.0, 0.05)  # pylint: disable=protected-access
  assert side == -1.0 and radius == pytest.approx(0.08)
  # A tie goes to the latest view.
  tie = Approach(APFConfig(), HandleType.LEVER)
  tie._vote(1.0, 0.1)  # pylint: disable=protected-access
  assert tie._vote(-1.0, 0.06) == (-1.0, 0.06)  # pylint: disable=protected-access
  # The door-frame side, seen from a base facing the door (yaw π: door −y is the base's +y).
  st1.grasp_door = Grasp(np.array([-0.08, 0.27, 1.0]), np.array([-1.0, 0.0, 0.0]), -1.0, 0.08)
  assert st1.grasp_in_base(np.array([1.0, 0.2, np.pi])).lever_side == 1.0
  assert st1.grasp_in_base(np.array([1.0, 0.2, 0.0])).lever_side == -1.0


def test_st1_waits_for_a_handle_class_and_takes_that_of_most_views():
  from mjxdoor.door_types import HandleType
  from mjxdoor.onboard.apf import task
  from mjxdoor.onboard.apf.st1_approach import Approach
  st1 = Approach(APFConfig(), None)  # the network has seen no handle yet
  assert st1.observe(None, (None, None, None, None, None)) == "handle class not known yet"
  st1.vote_class(None)
  assert st1.handle is None
  # A far first view takes the knob for a lever; the views closer in outvote it.
  for seen in (HandleType.LEVER, HandleType.KNOB, HandleType.KNOB):
    st1.vote_class(seen)
  assert st1.handle is HandleType.KNOB
  tie = Approach(APFConfig(), HandleType.BAR)
  tie.vote_class(HandleType.LEVER)
  assert tie.handle is HandleType.LEVER  # a tie goes to the latest view
  # A base standing still sees the same view again: one vote per viewpoint.
  still = Approach(APFConfig(), None)
  still.vote_class(HandleType.KNOB, np.array([-2.0, 0.0, 0.0]))
  for _ in range(5):
    still.vote_class(HandleType.LEVER, np.array([-0.85, 0.35, 0.0]))
  assert still.class_votes == [HandleType.KNOB, HandleType.LEVER]
  still.vote_class(HandleType.KNOB, np.array([-0.80, 0.35, 0.0]))  # 5 cm on: a new view
  assert still.handle is HandleType.KNOB

  class _Blind:
    def handle_class(self):
      raise ValueError("no handle in view: the network sees no handle")

  assert task._handle_class(_Blind()) is None  # pylint: disable=protected-access


@pytest.mark.parametrize("lateral, outcome", [(0.03, "done now"), (0.08, "done parked"),
                                              (0.20, "backs off")])
def test_st1_accepts_a_small_sideways_error_once_parked_and_backs_off_from_a_large_one(lateral, outcome):
  from mjxdoor.door_types import HandleType
  from mjxdoor.onboard.apf import st1_approach as sa
  from mjxdoor.onboard.apf.grasp_point import Grasp
  from mjxdoor.onboard.apf.subtask import DONE
  st1 = sa.Approach(APFConfig(), HandleType.KNOB)
  st1.grasp_door = Grasp(np.array([-0.07, 0.3, 1.0]), np.array([-1.0, 0.0, 0.0]), 1.0, 0.07)
  goal = st1.goal()
  # At the right depth and heading (facing +x, the door), out sideways (door frame y).
  r = _readings(base_pose=np.array([goal[0], goal[1] - lateral, 0.0]))
  steps = [st1(r, None) for _ in range(sa.PARKED_PERIODS + 1)]
  if outcome == "done now":
    assert steps[0].status == DONE
  elif outcome == "done parked":
    assert all(s.status != DONE for s in steps[:sa.PARKED_PERIODS - 1]) and steps[-1].status == DONE
  else:
    assert all(s.status != DONE for s in steps) and steps[-1].command.v < 0  # reversing


@pytest.mark.parametrize("width, angle, moving, opened", [
    (1.5, 1.30, False, True),    # a wide leaf stalled at 74°: 1.1 m clear, open enough
    (1.5, 1.30, True, False),    # still turning: open on towards the target
    (0.75, 1.30, False, False),  # a narrow leaf at 74° leaves 0.5 m: not for a 0.66 m robot
    (1.5, 1.00, False, False),   # below open_enough_angle, however wide
    (0.75, 1.62, True, True)])   # at the target angle
def test_a_stalled_door_is_open_once_the_robot_fits_through(width, angle, moving, opened):
  from mjxdoor.onboard.apf.opener import STALL_PERIODS, DoorOpener
  door = DoorOpener(APFConfig(), 1, 1)
  door.width, door.angle = width, angle
  door.history = [angle - (0.02 * (STALL_PERIODS - i) if moving else 0.0) for i in range(STALL_PERIODS)]
  assert door.opened is opened


def test_a_stalled_door_whose_hand_turned_less_than_its_path_is_open_by_the_path():
  """Held against a stiff knob spring and a closer, the hand yaws behind the leaf: its turn
  reads 64° where the grasp point's path round the hinge says 72°."""
  from mjxdoor.onboard.apf.door_arc import DoorArc
  from mjxdoor.onboard.apf.opener import STALL_PERIODS, DoorOpener
  door = DoorOpener(APFConfig(), 1, 1)
  hinge, radius = np.array([0.0, 0.75]), 1.43  # a 1.5 m Push-CCW door's, door frame
  start = hinge + radius * np.array([0.0, -1.0])
  door.arc = DoorArc.start(1, 1, np.r_[start, 1.0], np.eye(3), (-1.0, 0.0, 0.0), 0.9)
  door.width, door.angle = 1.5, np.radians(64)
  door.history = [door.angle] * STALL_PERIODS
  arc = lambda a: hinge + radius * np.array([np.sin(a), -np.cos(a)])
  door.path = [arc(a) for a in np.linspace(0.0, np.radians(60), 30)]
  assert not door.opened  # the path agrees with the hand: 60°, short of open_enough_angle
  door.path = [arc(a) for a in np.linspace(0.0, np.radians(72), 30)]
  assert door.opened


def test_st1_keeps_an_estimate_whole_views_gave_over_one_cut_off_by_the_image_border(monkeypatch):
  from mjxdoor.door_types import HandleType
  from mjxdoor.onboard.apf import st1_approach
  from mjxdoor.onboard.apf.grasp_point import Grasp
  # Stand-ins for detection: the grasp lies at the mask's mean column (in metres), as a
  # centroid does, so a mask cut off at the border pulls it inward.
  monkeypatch.setattr(st1_approach.hd, "estimate", lambda depth, mask, k, T, rng=None: hd.HandleEstimate(
      np.array([1.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), 100, 100))
  monkeypatch.setattr(st1_approach.hd, "backproject", lambda depth, mask, k: np.c_[
      np.argwhere(mask)[:, ::-1] * 0.01, np.ones(mask.sum())])
  monkeypatch.setattr(st1_approach, "grasp_point", lambda pts, c, n, v, handle: Grasp(
      np.array([1.0, pts[:, 0].mean(), 1.0]), np.asarray(n), 1.0, 0.0))

  def view(first_col, last_col):
    mask = np.zeros((24, 32), bool)
    mask[10:14, first_col:last_col + 1] = True
    return None, np.ones((24, 32)), mask, None, np.eye(4)

  r = Readings(*(np.zeros(7),) * 3, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
  st1 = st1_approach.Approach(APFConfig(), HandleType.BAR)
  assert st1_approach.touches_border(view(20, 31)[2]) and not st1_approach.touches_border(view(20, 30)[2])
  assert st1.observe(r, view(20, 31)) is None            # cut off, but nothing better yet
  assert st1.grasp_cut_off
  assert st1.observe(r, view(18, 30)) is None            # whole: replaces the cut-off one
  whole = st1.grasp_door.position.copy()
  assert whole[1] == pytest.approx(0.24)
  assert "border" in st1.observe(r, view(25, 31))        # cut off: ignored
  np.testing.assert_allclose(st1.grasp_door.position, whole)


@pytest.mark.parametrize("force, periods, contact", [
    (0.6, 3, True),    # a leaf that swings away from the palm: light, but held
    (0.6, 2, False),   # not held long enough yet
    (0.4, 6, False),   # below half the contact force: noise, not a handle
    (1.5, 1, True)])   # a handle that pushes back
def test_st2_feels_a_door_that_yields_as_contact(force, periods, contact):
  from mjxdoor.door_types import HandleType
  from mjxdoor.onboard.apf.grasp_point import Grasp
  from mjxdoor.onboard.apf.st2_unlatch import GraspAndUnlatch
  cfg = APFConfig()
  ee = arm_model.forward(READY).ee_pos
  st2 = GraspAndUnlatch(cfg, HandleType.BAR, Grasp(ee + [0.05, 0.0, 0.0], np.array([-1.0, 0.0, 0.0]), 1.0, 0.0), 0.0)
  st2.phase, st2.reach_target = "reach", ee.copy()
  for _ in range(periods):
    st2(Readings(READY, np.zeros(7), np.zeros(7), np.array([force, 0.0, 0.0]), np.zeros(3),
                 np.zeros(3), np.zeros(3)))
  assert (st2.phase == "grasp") is contact


def test_the_base_moves_in_slowly_while_the_hand_holds_the_door():
  from mjxdoor.onboard.apf.pass_through import ADVANCE_SPEED, PassThrough
  cfg = APFConfig()
  assert ADVANCE_SPEED < cfg.base.base_max_v
  from mjxdoor.onboard.apf.base_planner import pass_line
  line = pass_line(+1)

  def first_step(x, off, yaw):
    r = Readings(READY, np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(3),
                 np.array([x, line + off, yaw]), np.zeros(3))
    return PassThrough(cfg, r, psi_x=+1, psi_y=+1)(r)

  # The hand holds the door; the base, a third of a metre short of its goal and a little
  # off the doorway's line and turned, drives in at no more than ADVANCE_SPEED (0.25 m/s
  # at the old full speed), turning onto the line no faster than hold_max_omega (the free
  # base: base_max_omega).
  step = first_step(-0.6, 0.01, 0.08)
  assert 0.0 < step.command.v <= ADVANCE_SPEED + 1e-9
  assert 0.0 < abs(step.command.omega) <= cfg.base.hold_max_omega + 1e-9
  # Further off the line than a 0.75 m doorway leaves room for, it stops short of the wall.
  assert first_step(-0.6, 0.03, 0.0).command.v > 0.0
  assert first_step(-0.275, 0.03, 0.0).command.v == pytest.approx(0.0, abs=1e-9)


def test_drive_to_caps_the_turn_rate_it_is_given():
  from mjxdoor.onboard.apf import base_planner
  cfg = APFConfig()
  far_aside = (np.array([-1.0, 0.4, 0.0]), (0.5, 0.0))
  assert base_planner.drive_to(*far_aside, cfg)[1] == pytest.approx(-cfg.base.base_max_omega)
  assert base_planner.drive_to(*far_aside, cfg, max_omega=0.1)[1] == pytest.approx(-0.1)


def test_the_command_ramp_yields_to_the_joint_position_limits():
  from mjxdoor.onboard.apf import arm_model
  from mjxdoor.onboard.apf.task import _limit_velocities, limit_acceleration
  cfg = APFConfig()
  prev = np.array([0.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0])
  wanted = np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
  free = limit_acceleration(prev, wanted, 0.3)
  np.testing.assert_allclose(free, [0.3, 0.5, -0.3, 0, 0, 0, 0])
  # Joint 2 two hundredths of a radian inside its margin, still moving toward the limit at
  # 0.5 rad/s after the ramp: it slows to what one period's travel and a stop at the
  # acceleration limit leave it (v·dt + v²/2a = 0.02).
  q = np.zeros(7)
  q[1] = arm_model.UPPER[1] - cfg.arm.joint_limit_margin - 0.02
  out = limit_acceleration(prev, wanted, 0.3, *_limit_velocities(q, cfg))
  dt, a = cfg.control_dt, cfg.arm.joint_acceleration_limit
  assert out[1] * dt + out[1] ** 2 / (2 * a) == pytest.approx(0.02) and out[1] < free[1]
  np.testing.assert_allclose(np.delete(out, 1), np.delete(free, 1))  # continuous joints: no bound


def test_a_joint_driven_at_its_limit_brakes_on_the_ramp_and_stops_short_of_the_margin():
  # Asked for full speed toward its limit all the way, joint 4 slows down in steps the ramp
  # allows and comes to rest inside the margin: bounded by one period's room alone, it ran
  # on at speed and was stopped in one period (0.39 rad/s where the ramp allows 0.30).
  from mjxdoor.onboard.apf import arm_model
  from mjxdoor.onboard.apf.task import _limit_velocities, limit_acceleration
  cfg = APFConfig()
  dt, step = cfg.control_dt, cfg.arm.joint_acceleration_limit * cfg.control_dt
  hi = arm_model.UPPER[3] - cfg.arm.joint_limit_margin
  q, sent = np.zeros(7), np.zeros(7)
  q[3] = hi - 0.6
  wanted = np.zeros(7)
  wanted[3] = 1.2
  speeds = []
  for _ in range(40):
    new = limit_acceleration(sent, wanted, step, *_limit_velocities(q, cfg))
    assert np.abs(new - sent).max() <= step + 1e-9
    q, sent = q + new * dt, new
    assert q[3] <= hi + 1e-9
    speeds.append(sent[3])
  assert max(speeds) > 0.5 and sent[3] < 1e-3 and q[3] > hi - 0.02


def test_a_policys_push_reads_the_door_angle_from_the_path_where_the_hands_turn_lags():
  """``DoorOpener.observe_policy``: on a knob the hand yaws behind the leaf (here by 13 %:
  87° read at a 100° stop); the turn along the grasp point's fitted path reads the leaf."""
  from types import SimpleNamespace

  from mjxdoor.onboard.apf.opener import DoorOpener
  hinge, p0 = np.array([0.02, 0.36]), np.array([-0.1, -0.30, 1.0])
  r = Readings(np.array(READY), np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(3),
               np.array([-0.8, 0.0, 0.0]), np.zeros(3))
  rot = lambda a: np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
  thetas = np.linspace(0.02, 1.75, 60)
  follow, bumpy = DoorOpener(APFConfig(), +1, +1), DoorOpener(APFConfig(), +1, +1)
  for opener in (follow, bumpy):
    opener.begin(r, p0, np.eye(3))
  for i, theta in enumerate(thetas):
    pos = np.r_[hinge + rot(theta)[:2, :2] @ (p0[:2] - hinge), 1.0]
    follow.observe_policy(SimpleNamespace(pos_door=pos, rot_door=rot(0.87 * theta)))
    off_arc = pos + np.array([0.03 * (i % 2), 0.0, 0.0])  # a slipping grasp: no arc to fit
    bumpy.observe_policy(SimpleNamespace(pos_door=off_arc, rot_door=rot(0.87 * theta)))
  assert follow.angle == pytest.approx(1.75, abs=0.01) and follow.history[-1] == follow.angle
  assert bumpy.angle == pytest.approx(0.87 * 1.75, abs=1e-6)  # the hand's turn, as before
  # The pass swings the leaf on from the path's reading too: here it and the turn agree on
  # 1.75 rad for the knob; a hand yawed ahead of a lever's leaf reads the turn high.
  assert follow.pass_angle == pytest.approx(follow.angle)
  assert bumpy.pass_angle == bumpy.angle
  ahead = DoorOpener(APFConfig(), +1, +1)
  ahead.begin(r, p0, np.eye(3))
  for theta in np.linspace(0.02, 1.5, 60):
    pos = np.r_[hinge + rot(theta)[:2, :2] @ (p0[:2] - hinge), 1.0]
    ahead.observe_policy(SimpleNamespace(pos_door=pos, rot_door=rot(1.07 * theta)))
  assert ahead.angle == pytest.approx(1.07 * 1.5, abs=1e-6)  # ST4 is done by the larger
  assert ahead.pass_angle == pytest.approx(1.5, abs=0.01)
  ahead.observe(SimpleNamespace(pos_door=pos, rot_door=rot(1.5)))  # APF's push: the turn
  assert ahead.pass_angle == ahead.angle == pytest.approx(1.5)
  # What the pass is handed: the hand still holds the handle, so nothing to back off along.
  handoff = ahead.handoff()
  assert handoff.angle == ahead.pass_angle and handoff.arc is ahead.arc
  assert handoff.retreat_door is None and handoff.leaf is None


def test_a_pull_door_hands_the_pass_its_leaf_and_the_way_out_only_once_pushed_from_inside():
  from mjxdoor.onboard.apf.pull_then_push import PullThenPush
  opener = PullThenPush(APFConfig(), -1, +1)
  assert opener.handoff().retreat_door is None and opener.handoff().leaf is None
  opener.retreat, opener.leaf = np.array([1.0, 0.0, 0.0]), (np.zeros(2), np.ones(2))
  opener.angle = 1.6
  h = opener.handoff()
  assert h.retreat_door is opener.retreat and h.leaf is opener.leaf and h.angle == 1.6


def test_looking_for_a_handle_the_base_sweeps_both_ways_about_its_start():
  from mjxdoor.onboard.apf.st1_approach import SEARCH_RATE, search_direction
  cfg = APFConfig()
  heading = np.cumsum([SEARCH_RATE * search_direction(m) * cfg.control_dt
                       for m in range(1, cfg.st1.detection_retries + 1)])
  # Before ST1 gives up it has looked 0.9 rad to the left and to the right of where it began
  # (it used to turn back only to its start, never looking the other way).
  assert heading.max() == pytest.approx(0.9) and heading.min() == pytest.approx(-0.9)
  assert heading[14] == pytest.approx(0.9) and heading[44] == pytest.approx(-0.9)


def test_the_lidar_places_a_leaf_at_its_angle_and_says_nothing_without_returns():
  from mjxdoor import robot_spec as rs
  from mjxdoor.onboard.apf import leaf_scan
  rng = np.random.default_rng(0)
  hinge, closed = np.array([0.0, -0.55]), np.array([0.0, 1.0])  # a Pull-CCW leaf, 1.1 m
  for angle in (0.0, 0.4, 0.9, 1.6):
    along = np.linspace(0.05, 1.1, 60)
    leaf = hinge + along[:, None] * np.array([-np.sin(angle), np.cos(angle)])
    # The wall's face either side of the doorway, the latch jamb, a stray return far off.
    wall = np.array([[-0.05, y] for y in np.r_[np.linspace(-2.0, -0.6, 20), np.linspace(0.6, 2.0, 20)]])
    points = np.vstack([leaf, wall, [[-0.02, 0.55], [-3.0, 0.4]]])
    points = points + rng.normal(0.0, 0.02, points.shape)
    seen = leaf_scan.leaf_angle(points, hinge, closed, +1, 1.1)
    assert seen == pytest.approx(angle, abs=0.03)
  assert leaf_scan.leaf_angle(wall, hinge, closed, +1, 1.1) is None  # the wall alone: no leaf
  # The same leaf seen from the base: the scan's returns back in the door frame.
  pose = np.array([-1.5, 0.1, 0.3])
  lidar = pose[:2] + rs.LIDAR_XYZ[0] * np.array([np.cos(pose[2]), np.sin(pose[2])])
  rel = leaf - lidar
  ranges, beams = np.linalg.norm(rel, axis=1), np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]
  back = leaf_scan.scan_points_door(np.r_[ranges, np.inf], np.r_[beams, 0.0], pose)
  assert np.allclose(back, leaf)


def test_the_lidar_measures_a_leafs_hinge_angle_and_edge_where_the_pull_misread_them():
  """``leaf_scan.leaf_line``: from a pull's estimate 8 cm off the hinge and 5° off the angle
  (a policy's grip slid along the lever), the returns' line gives the hinge within 1 cm, the
  angle within 1°, and the edge no nearer than it is (an edge put too near would send the
  hand round into the leaf). A leaf near the wall's plane, or no leaf, gives None."""
  from mjxdoor.onboard.apf import leaf_scan
  rng = np.random.default_rng(1)
  hinge, closed, hinge_x = np.array([-0.02, -0.625]), np.array([0.0, 1.0]), -0.02
  wall = np.array([[-0.05, y] for y in np.r_[np.linspace(-2.0, -0.7, 20), np.linspace(0.7, 2.0, 20)]])
  for angle, width in ((0.85, 1.25), (1.2, 0.75), (0.6, 1.5)):
    edge = width - 0.005
    along = np.arange(0.05, edge, 0.015)
    leaf = hinge + along[:, None] * np.array([-np.sin(angle), np.cos(angle)])
    points = np.vstack([leaf, wall, [[-3.0, 0.4]]]) + rng.normal(0.0, 0.008, (len(leaf) + 41, 2))
    guess = hinge + np.array([0.08, -0.05])
    line = leaf_scan.leaf_line(points, guess, closed, +1, angle - 0.08, hinge_x, width + 0.1)
    assert np.linalg.norm(line.hinge - hinge) < 0.01
    assert line.angle == pytest.approx(angle, abs=np.radians(1.0))
    assert abs(line.edge - edge) < 0.03
  near_wall = hinge + np.arange(0.05, 1.0, 0.015)[:, None] * np.array([-np.sin(0.1), np.cos(0.1)])
  assert leaf_scan.leaf_line(near_wall, hinge, closed, +1, 0.1, hinge_x, 1.1) is None
  assert leaf_scan.leaf_line(wall, hinge, closed, +1, 0.85, hinge_x, 1.3) is None
