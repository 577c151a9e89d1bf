"""The APF pipeline on the simulated robot: ST3 on every opening type, a short full run,
the safety stop, and the clear states for a blind or broken sensor."""
import numpy as np
import pytest

from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard import Policy, PolicyContract
from mjxdoor.onboard.apf import readings as rd
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.st1_approach import Approach
from mjxdoor.onboard.apf.st3_explore import ExploreDoor, opening_type
from mjxdoor.onboard.apf.subtask import DONE, FAILED
from mjxdoor.onboard.apf.task import run_task
from mjxdoor.sim import full_scene
from mjxdoor.sim.apf_full import run_full
from mjxdoor.sim.robot import SimRobot

RELEASE = APFConfig().with_changes({"st4.pull_block": False})
"""A pull door let go at the pull's end and pushed on from inside, not held open by the base
(``st4.pull_block``): the way a doorway too narrow to back through and ``pull_block = False``
take."""


def _run_subtask(robot, subtask, periods: int):
  """``subtask`` on the robot until it ends (or ``periods`` run out): (it, its last step)."""
  for _ in range(periods):
    step = subtask(rd.Readings.from_robot(robot))
    robot.command(step.command.joint_velocity, step.command.v, step.command.omega)
    robot.step()
    if step.status != "running":
      break
  return subtask, step


def _explore(robot, periods: int = 150):
  """ST3 on the robot until it ends (or ``periods`` run out): (the subtask, its last step)."""
  return _run_subtask(robot, ExploreDoor(APFConfig(), rd.Readings.from_robot(robot)), periods)


@pytest.mark.parametrize("kind", list(OpeningType))
def test_st3_names_every_opening_type(kind):
  # From the RL start: hand on the handle, latch released, door closed.
  robot = SimRobot.st4(0.9, 0.0, kind)
  st3, step = _explore(robot)
  assert step.status == DONE, step.note
  assert opening_type(st3.psi_x, st3.psi_y) is kind
  assert robot.door_angle() > 0.02 and not robot.collided  # it found out by opening the door


def test_st3_reports_a_latched_door_as_failed_unlatch():
  robot = SimRobot(SimRobot.st4(0.9, 0.0).cfg.replace(latched=True))
  from mjxdoor import kinematics
  kinematics.place_for_grasp(robot.m, robot.d, 0.0, 1)
  st3, step = _explore(robot)
  assert step.status == FAILED and "latched" in step.note
  assert abs(robot.door_angle()) < 0.01


def test_a_short_full_sequence_succeeds():
  # The renderer's masks: this tests the pipeline, not the segmentation network.
  r = run_full("push_ccw", "lever", 0.9, seed=0, masks="renderer")
  assert r.masks == "renderer" and r.task.handle_class == "lever"
  assert r.success, r.task.reason
  names = [rec.name for rec in r.task.records]
  assert names == ["ST1", "ST2", "ST3", "ST4", "PASS", "DRIVE"]
  assert all(rec.outcome == "done" and rec.exited_s >= rec.entered_s for rec in r.task.records)
  assert r.task.opening == "push_ccw" and r.grasp_error() < 0.03
  assert r.final_base_x > 0.5 and r.max_clear_width >= 0.66 and not r.collided


def test_joint_commands_ramp_so_a_knob_door_is_opened_gently(monkeypatch):
  # A push-CCW knob door: where ST4 takes over, the IK asks joints 1 and 3 for ±0.8 rad/s at
  # once; sent unramped, that step saturated both joints against each other (74 N).
  sent = []
  command = SimRobot.command

  def recording(self, joint_vel, v, omega):
    sent.append(np.array(joint_vel, float))
    return command(self, joint_vel, v, omega)

  monkeypatch.setattr(SimRobot, "command", recording)
  cfg = APFConfig()
  r = run_full("push_ccw", "knob", 0.9, seed=0, masks="renderer", cfg=cfg)
  assert r.success, r.task.reason
  assert r.metrics["peak_force"] < 45.0
  # The whole task, the pass's fold included: a joint nearing its position limit brakes on
  # the ramp (``task._limit_velocities``) instead of being stopped there in one period.
  sent = np.array(sent)
  step = np.abs(np.diff(sent, axis=0)).max(1)
  moving = np.abs(sent[1:]).max(1) > 0  # the final stops are not ramped
  assert step[moving].max() <= cfg.arm.joint_acceleration_limit * cfg.control_dt + 1e-9


def test_a_pulled_leaf_that_swings_ahead_of_the_pushing_hand_is_caught_up_with():
  # 1.5 m pull bar door: the push from inside sent the leaf coasting to 73° while the hand,
  # out of contact, held its estimate at 56° and its target within LEAD of it — 40 s stuck.
  r = run_full("pull_cw", "bar", 1.5, seed=0, cfg=RELEASE)
  assert r.success, r.task.reason
  st4 = next(rec for rec in r.task.records if rec.name == "ST4")
  assert st4.duration_s < 35.0


def test_the_full_sequence_runs_on_the_shipped_segmentation_by_default():
  # ST1 sees only the RGB-D image and the network's mask and class (a knob: the learned
  # masks open every knob and bar door of the APF grid, docs/BENCHMARKS.md).
  r = run_full("pull_cw", "knob", 0.9, seed=1)
  assert r.masks == "learned" and r.task.handle_class == "knob"
  assert r.success, r.task.reason
  assert r.task.opening == "pull_cw" and r.grasp_error() < 0.04


def test_hard_force_limit_stops_the_robot():
  # The palm pressing the handle exceeds it (26 N); the approach's free motion does not:
  # its largest jolt between readings is 4.8 N, what the monitor now watches too.
  cfg = APFConfig().with_changes({"safety.hard_force_limit": 6.0})
  robot = full_scene.make_robot("push_ccw", "lever", 0.9, seed=0, control_dt=cfg.control_dt)
  res = run_task(robot, cfg, max_time=40.0)
  assert res.state == "STOPPED" and "hard force limit" in res.reason
  assert res.records[-1].name == "ST2" and res.records[-1].outcome == "stopped"
  np.testing.assert_array_equal(robot.commanded, 0.0)
  for _ in range(3):
    robot.step()
  assert np.abs(robot.joint_states()[1]).max() < 0.05


class _SaturatedSensor:
  """The simulated robot with a wrist sensor stuck at its end of range."""

  def __init__(self, robot):
    self._robot = robot

  def __getattr__(self, name):
    return getattr(self._robot, name)

  def wrist_wrench(self):
    return np.array([0.0, 0.0, 250.0]), np.zeros(3)


def test_saturated_force_reading_is_a_sensor_fault_not_a_motion():
  robot = full_scene.make_robot("push_ccw", "lever", 0.9, seed=0)
  start = robot.odometry()[0].copy()
  res = run_task(_SaturatedSensor(robot))
  assert res.state == "STOPPED" and "sensor fault" in res.reason and "saturated" in res.reason
  assert np.allclose(robot.odometry()[0], start, atol=1e-3)


@pytest.mark.parametrize("broken", ["empty mask", "nan depth"])
def test_blind_camera_gives_no_handle_never_a_pose(broken):
  robot = full_scene.make_robot("push_ccw", "knob", 0.9, seed=0)
  rgb, depth, mask, k, pose = robot.handle_view()
  assert mask.sum() > 30  # the real view shows the handle
  view = (rgb, np.full_like(depth, np.nan), mask, k, pose) if broken == "nan depth" else (
      rgb, depth, np.zeros_like(mask), k, pose)
  st1 = Approach(APFConfig(), HandleType.KNOB)
  r = rd.Readings.from_robot(robot)
  for _ in range(APFConfig().st1.detection_retries + 1):
    step = st1(r, view)
  assert step.status == FAILED and "no handle" in step.note
  assert st1.grasp_door is None  # nothing was guessed


class _StillPolicy:
  """The exported-policy interface (contract, act, to_physical), commanding no motion."""

  def __init__(self):
    self.contract = PolicyContract()  # 53 readings in, joint velocities out, no hand-over
    self.observations, self.door_signs = [], []

  def act(self, obs, door_signs=None):
    self.observations.append(np.asarray(obs))
    self.door_signs.append(door_signs)
    return np.zeros(9)

  def to_physical(self, action):
    return action


def test_st4_can_be_run_by_an_exported_policy():
  policy = _StillPolicy()
  cfg = APFConfig().with_changes({"st4.st4_timeout": 2.0})
  r = run_full("push_ccw", "lever", 0.9, seed=0, cfg=cfg, policy=policy, masks="renderer")
  names = [rec.name for rec in r.task.records]
  assert names == ["ST1", "ST2", "ST3", "ST4"] and r.task.opening == "push_ccw"
  # ST1–ST3 by APF, then one 53-number observation per 0.2 s period for the policy.
  assert 10 <= len(policy.observations) <= 11
  assert all(o.shape == (53,) and np.all(np.isfinite(o)) for o in policy.observations)
  push_ccw = OpeningType.PUSH_CCW
  assert set(policy.door_signs) == {(push_ccw.psi_x, push_ccw.psi_y)}  # the type ST3 found
  assert r.task.state == "FAILED" and "not open" in r.task.reason  # a still policy opens nothing


def test_apf_benchmark_hands_st4_to_a_policy_file_and_refuses_a_bad_one(tmp_path, monkeypatch):
  from mjxdoor.onboard import PolicyFileError
  from mjxdoor.sim import apf_benchmark, apf_full

  seen, seen_cfg = [], []

  def fake_run_full(*args, policy=None, cfg=None, **kwargs):
    seen.append(policy)
    seen_cfg.append(cfg)
    raise RuntimeError("the simulator broke")

  monkeypatch.setattr(apf_full, "run_full", fake_run_full)
  row = apf_benchmark._one(("push_ccw", "knob", 0.9, 0, "renderer", "tests/fixtures/door_any_signs.npz",  # pylint: disable=protected-access
                            {"guard.rl_guard_force": 30.0}))
  assert isinstance(seen[-1], Policy) and seen[-1].contract.observe_door_signs
  # One door's error is recorded as that door's failure, named; the grid goes on.
  assert row["success"] is False and row["state"] == "ERROR"
  assert row["reason"] == "error: RuntimeError: the simulator broke" and row["width"] == 0.9
  assert "error: RuntimeError: the simulator broke" in apf_benchmark.summary([row])
  assert seen_cfg[-1].guard.rl_guard_force == 30.0  # --apf-set reaches every run's config
  apf_benchmark._one(("push_ccw", "knob", 0.9, 0, "renderer", None, {}))  # pylint: disable=protected-access
  assert seen[-1] is None and seen_cfg[-1] == APFConfig()  # no policy: APF's own ST4
  bad = tmp_path / "bad.npz"
  bad.write_bytes(b"not a policy")
  with pytest.raises(PolicyFileError):
    apf_benchmark.main(["--policy", str(bad), "--timing-only"])
  # APFConfig changes are checked, by name, before any run starts.
  assert apf_benchmark.apf_changes(["guard.rl_guard_force=0", "st1.detection_retries=5",
                                    "guard.rl_pull_handover=false"]) == {
      "guard.rl_guard_force": 0.0, "st1.detection_retries": 5, "guard.rl_pull_handover": False}
  for bad_change, message in (("guard.rl_gaurd_force=0", "guard has rl_guard_force"),
                              ("rl_guard_force=0", "GROUP.KNOB"),
                              ("st4.open_speed=fast", "not a number"),
                              ("guard.rl_pull_handover=0.5", "not true or false"),
                              ("guard.rl_guard_stop=2", "rl_guard_stop")):
    with pytest.raises(SystemExit, match=message):
      apf_benchmark.main(["--apf-set", bad_change, "--timing-only"])


def test_on_a_pull_door_the_policy_pulls_and_apf_lets_go_and_pushes():
  """``guard.rl_pull_handover``: an RL ST4 on a pull door is APF's pull phase (``PullThenPush``);
  at ``st4.pull_release_angle`` APF takes over to let go and push the leaf from its inner face.
  ST3 hands over a door already ajar (about 0.1 rad), so with the release angle below that
  the policy commands one period and APF takes the door from there (under the drivers'
  acceleration limits its push then runs past the 2 s timeout). With the handover off the
  policy commands until ST4 times out."""
  cfg = APFConfig().with_changes({"st4.pull_release_angle": 0.02, "st4.st4_timeout": 2.0})
  handed = _StillPolicy()
  r = run_full("pull_ccw", "lever", 0.9, seed=0, cfg=cfg, policy=handed, masks="renderer")
  assert r.task.opening == "pull_ccw"
  assert len(handed.observations) == 1
  assert r.task.reason.startswith("ST4: ") and r.task.records[-1].name == "ST4"
  alone = _StillPolicy()
  r = run_full("pull_ccw", "lever", 0.9, seed=0,
               cfg=cfg.with_changes({"guard.rl_pull_handover": False}), policy=alone,
               masks="renderer")
  assert 10 <= len(alone.observations) <= 11 and "not open" in r.task.reason
  with pytest.raises(ValueError, match="rl_pull_handover must be True or False"):
    APFConfig().with_changes({"guard.rl_pull_handover": 0.5})


def test_apf_takes_a_pull_over_from_a_policy_too_slow_and_pulls_the_door_on():
  """A policy that pulls a door less than ``POLICY_MIN_TURN`` in ``POLICY_SLOW_TIME`` hands
  the pull to APF, which pulls on from there (the generalist crept Pull-CW knob doors and ST4
  timed out). A still policy commands for exactly that long; APF then opens the door."""
  from mjxdoor.onboard.apf import pull_then_push
  cfg = APFConfig().with_changes({"st4.st4_timeout": 9.0})
  still, widest = _StillPolicy(), [0.0]
  on_step = lambda robot, t: widest.__setitem__(0, max(widest[0], robot.door_angle()))
  r = run_full("pull_ccw", "lever", 0.9, seed=0, cfg=cfg, policy=still, masks="renderer",
               on_step=on_step)
  assert len(still.observations) == round(pull_then_push.POLICY_SLOW_TIME / cfg.control_dt)
  assert r.task.apf_took_over_at is not None and r.task.apf_took_over_at < 0.2
  assert widest[0] > r.task.apf_took_over_at + 0.3  # APF pulled it on


def test_after_a_turned_policy_pull_the_push_from_inside_squares_the_base_and_the_robot_passes():
  """The generalist pulls the 1.25 m Pull-CCW lever door of seed 1 (no closer) and leaves its
  base turned 0.44 rad. Pushing the leaf on from inside from there folded the elbow to its
  limit by 70°, the leaf still in the base's lane, and DRIVE stopped short of it. The base now
  turns square while the side pushes, and the robot gets through untouched."""
  from mjxdoor import door_model
  from mjxdoor.sim.compare import GENERALIST
  yaws = []
  r = run_full("pull_ccw", "lever", 1.25, seed=1, masks="renderer", policy=Policy.load(GENERALIST),
               door=door_model.of("real", 1.25, 1), cfg=RELEASE,
               on_step=lambda robot, t: yaws.append((t, float(robot.odometry()[0][2]))))
  assert r.success and not r.collided, r.task.reason
  st4 = next(rec for rec in r.task.records if rec.name == "ST4")
  turned = max(abs(y) for t, y in yaws if st4.entered_s < t < st4.exited_s)
  squared = abs(next(y for t, y in yaws if t >= st4.exited_s - 1e-6))
  assert turned > 0.35 and squared < 0.1


def test_on_a_push_door_apf_takes_over_from_the_policy_at_the_push_handover_angle():
  """``guard.rl_push_handover_angle``: past it (estimated), APF's opener opens the push door on from
  where the policy left it. ST3 hands over a door already ajar, so with the angle below that
  the policy commands one period and APF the rest: the door opens, where a still policy left
  alone keeps it as ST3 left it."""
  cfg = APFConfig().with_changes({"st4.st4_timeout": 4.0})
  handed, alone = _StillPolicy(), _StillPolicy()
  taken = run_full("push_ccw", "lever", 0.9, seed=0,
                   cfg=cfg.with_changes({"guard.rl_push_handover_angle": 0.02}), policy=handed,
                   masks="renderer")
  kept = run_full("push_ccw", "lever", 0.9, seed=0, cfg=cfg, policy=alone, masks="renderer")
  assert len(handed.observations) == 1 and len(alone.observations) >= 19
  assert taken.max_clear_width > kept.max_clear_width + 0.1
  with pytest.raises(ValueError, match="rl_push_handover_angle"):
    APFConfig().with_changes({"guard.rl_push_handover_angle": -0.1})


# After an RL pull, APF pushes the leaf on from its inner face, the fingertips toed in.
# The hand-over generalist's 1.25 m Pull-CCW lever door (base backed off and turned −0.23
# rad): at 0.2 rad the wrist behind the gripper grazed the leaf (0.04 mm); the shipped 0.4 rad
# clears it. (The guard-trained one's knob door grazed at 0.3 rad while ST2 still stopped the
# knob at 52°; turned on to its 70° stop, it clears the leaf at 0.1 rad too.)
@pytest.mark.parametrize("policy_file, handle, too_little", [
    ("tests/fixtures/door_any_handover.npz", "lever", 0.2)])
def test_after_an_rl_pull_apf_pushes_the_leaf_on_without_grazing_it(policy_file, handle,
                                                                     too_little):
  policy = Policy.load(policy_file)
  shipped = run_full("pull_ccw", handle, 1.25, seed=0, policy=policy, masks="renderer",
                     cfg=RELEASE)
  assert shipped.success and not shipped.collided, shipped.task.reason
  grazing = run_full("pull_ccw", handle, 1.25, seed=0, policy=policy, masks="renderer",
                     cfg=RELEASE.with_changes({"st4.pull_push_toe_in": too_little}))
  assert grazing.collided and not grazing.success


def test_from_a_turned_rl_end_pose_the_base_backs_out_lines_up_and_passes():
  """The guard-trained generalist opens a 0.75 m Push-CCW lever door alone and leaves its base
  at (−0.21, 0.14) m, turned 0.66 rad. Moving in holding the door from there slid the base
  into the jamb and left it stuck at the wall; now the hand lets go where it is, the base
  backs out, lines up with the doorway and drives through without touching anything."""
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  staged = run_full("push_ccw", "lever", 0.75, seed=0, policy=policy, masks="renderer")
  assert staged.success and not staged.collided, staged.task.reason
  assert [r.name for r in staged.task.records][-2:] == ["PASS", "DRIVE"]
  as_before = APFConfig().with_changes({"passing.pass_ready_yaw": 4.0,
                                       "passing.drive_align_offset": 1.0,
                                       "passing.drive_align_yaw": 4.0})
  jammed = run_full("push_ccw", "lever", 0.75, seed=0, policy=policy, masks="renderer",
                    cfg=as_before)
  assert jammed.collided and not jammed.success


def test_trace_pipeline_draws_the_run_from_above(tmp_path, capsys):
  import importlib.util
  spec = importlib.util.spec_from_file_location("trace_pipeline", "experiments/trace_pipeline.py")
  trace = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(trace)
  png = tmp_path / "top.png"
  trace.main("push_ccw", "lever", 0.75, "tests/fixtures/door_any_handover_guard.npz",
             plot=str(png))
  out = capsys.readouterr().out
  assert out.startswith("DONE") and "no collision" in out
  assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_after_a_long_rl_pull_the_base_keeps_the_way_round_the_leaf_within_reach(monkeypatch):
  """The guard-trained generalist pulls Pull-CW lever doors on to 1.07 rad and leaves its base
  1.3–1.8 m back. On the 0.75 m door (seed 0) it ends turned 1.1 rad, the leaf's edge out of
  reach at its side: the base now turns toward the waypoint (``workspace.reach_turn``), where
  driving along its heading alone left the hand 9 cm short."""
  from mjxdoor.onboard.apf import workspace
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  clean = run_full("pull_cw", "lever", 0.75, seed=0, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert clean.success and not clean.collided, clean.task.reason
  monkeypatch.setattr(workspace, "reach_turn", lambda *args: 0.0)
  short = run_full("pull_cw", "lever", 0.75, seed=0, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert "could not get round the leaf" in short.task.reason


def test_before_the_arm_folds_the_base_backs_away_from_a_pull_doors_open_leaf(monkeypatch):
  """Seed 1 of the same door: pushed open from inside, the base stands turned 0.7 rad toward
  the open leaf, and the folded hand would stand on its free edge (156 N, the hard limit).
  The pass now backs the base away until the fold clears the leaf (``back_away``). (The push
  from inside now also squares the base, ``pull_then_push.square_turn``; either saves this
  door, neither does not.)"""
  from mjxdoor.onboard.apf import pass_through, pull_then_push
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  clean = run_full("pull_cw", "lever", 0.75, seed=1, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert clean.success and not clean.collided, clean.task.reason
  with monkeypatch.context() as patch:
    patch.setattr(pull_then_push, "square_turn", lambda *args: 0.0)
    backed = run_full("pull_cw", "lever", 0.75, seed=1, policy=policy, masks="renderer",
                   cfg=RELEASE)
    patch.setattr(pass_through, "BACK_AWAY_MAX", 0.0)
    folded_into = run_full("pull_cw", "lever", 0.75, seed=1, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert backed.success and not backed.collided, backed.task.reason
  assert not folded_into.success
  # On the 0.9 m door the arm ended in another IK branch (joint 4 4.5 rad from q_init): its
  # move home sweeps wider, and the base keeps FAR_SWEEP_MARGIN more off the leaf. (Under the
  # drivers' acceleration limits that sweep no longer strikes the leaf without the margin.)
  wide = run_full("pull_cw", "lever", 0.9, seed=0, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert wide.success and not wide.collided, wide.task.reason


def test_going_round_the_leaf_the_base_keeps_each_waypoint_well_within_reach():
  """On the 1.25 m Pull-CW lever door the same policy's pull left the first waypoint round
  the edge 0.40 m from joint 1, inside the usual reach band but too near for a hand pointing
  along the leaf: the base keeps each waypoint at ``st4.around_reach`` (0.6 m). (Under the
  drivers' acceleration limits the pull ends elsewhere and 0.4 m gets round too.)"""
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  kept = run_full("pull_cw", "lever", 1.25, seed=0, policy=policy, masks="renderer")
  assert kept.success and not kept.collided, kept.task.reason
  assert any(r.name == "PASS" and r.outcome == "done" for r in kept.task.records)


def test_a_policy_pushing_a_knob_door_to_its_stop_is_seen_to_have_opened_it(monkeypatch):
  """The guard-trained generalist opens the 0.75 m Push-CW knob door to its 100° stop, but the
  hand's turn on the knob read 87°, and the policy pushed on against the stop until ST4 timed
  out. Read from the grasp point's path (``DoorOpener.observe_policy``), the door is open."""
  from mjxdoor.onboard.apf.opener import DoorOpener
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  cfg = APFConfig().with_changes({"st4.st4_timeout": 12.0})
  opened = run_full("push_cw", "knob", 0.75, seed=0, policy=policy, masks="renderer", cfg=cfg)
  assert opened.success and not opened.collided, opened.task.reason
  monkeypatch.setattr(DoorOpener, "observe_policy", DoorOpener.observe)
  by_the_hand = run_full("push_cw", "knob", 0.75, seed=0, policy=policy, masks="renderer", cfg=cfg)
  import re
  read = re.search(r"not open after 12 s \((\d+)° estimated\)", by_the_hand.task.reason)
  assert read and int(read.group(1)) < 95, by_the_hand.task.reason  # the stop is at 100°


def test_a_grip_that_slid_along_a_lever_still_finds_the_leafs_edge(monkeypatch):
  """The guard-trained generalist's pull of the 1.5 m Pull-CW lever door let the grip slide
  along the lever: a circle with a free centre fitted to its path came 32 cm off the hinge,
  and the leaf's width estimated from the hand's turn instead (1.18 m) sent the hand round on
  the leaf's near side. The circle held on the hinge line finds the edge; with free fits
  alone the push now fails by name instead of passing into the leaf (155 N)."""
  from mjxdoor.onboard.apf import door_arc
  policy = Policy.load("tests/fixtures/door_any_handover_guard.npz")
  found = run_full("pull_cw", "lever", 1.5, seed=0, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert found.success and not found.collided, found.task.reason
  free = door_arc.fit_circle
  monkeypatch.setattr(door_arc, "fit_circle", lambda points, centre_x=None: free(points))
  missed = run_full("pull_cw", "lever", 1.5, seed=0, policy=policy, masks="renderer",
                   cfg=RELEASE)
  assert "the push never met the leaf" in missed.task.reason


def test_through_a_closer_door_the_base_drives_past_the_leaf_before_it_swings_back():
  """A 0.9 m Push-CCW door with a 12 N·m closer (real doors, seed 0). Once let go, the leaf
  swings back; waiting while the arm folded (6 s), then stopping 0.9 m in, left the base in
  its sweep and the leaf met the base's side. Now the base drives on while the arm folds, at
  DRIVE_SPEED, until its rear is past the leaf's free edge."""
  from mjxdoor import door_model
  from mjxdoor import robot_spec as rs
  door = door_model.of("real", 0.9, 0)
  assert door.closer_moment > 10.0
  angles = []
  r = run_full("push_ccw", "lever", 0.9, seed=0, masks="renderer", door=door,
               on_step=lambda robot, t: angles.append(robot.door_angle()))
  assert r.success and not r.collided, r.task.reason
  assert angles[-1] < max(angles) - 0.1  # the closer was swinging it back as the base left
  assert r.final_base_x - rs.BASE_LENGTH_REAR > 0.9  # the rear past the 0.9 m leaf's edge


@pytest.mark.parametrize("width, yaw", [(1.4, -0.115), (1.5, None)])
def test_the_leaf_of_a_wide_closer_door_is_swung_on_before_the_hand_lets_go(
    monkeypatch, width, yaw):
  """Wide doors with a 14–17 N·m closer (real doors, seed 0), ST4 by APF, as ``mjxdoor
  compare`` runs them. Once let go, the leaf swings back while the hand backs off the handle
  and the base drives out of its sweep. Let go where ST4 left it (75–90°), not swung on to
  95° first, the leaf came back onto the folding arm or the base's side."""
  from mjxdoor import door_model
  from mjxdoor.onboard.apf import pass_through
  door = door_model.of("real", width, 0)
  assert door.closer_moment > 13.0
  run = lambda: run_full("push_ccw", "lever", width, seed=0, masks="renderer", door=door,
                         yaw=yaw)
  passed = run()
  assert passed.success and not passed.collided, passed.task.reason
  monkeypatch.setattr(pass_through, "WIDEN_ANGLE", 0.0)
  caught = run()
  assert not caught.success and (caught.collided or caught.task.state == "STOPPED")


def test_after_a_policys_push_the_leaf_is_swung_on_from_the_grasp_points_path(monkeypatch):
  """The shipped policy's ST4 on a 1.25 m door with a 15 N·m closer (real doors, seed 0), as
  ``mjxdoor compare`` runs it, then the pass. A policy may yaw the hand ahead of the leaf:
  the policy shipped at 7921254 did here, its hand's turn reading 92° with the leaf at 86°,
  and swung on from that reading the leaf was let go at 88° and came back onto the base
  (docs/FINDINGS.md). The pass is handed the angle along the grasp point's path."""
  from mjxdoor import door_model
  from mjxdoor.onboard.apf.opener import DoorOpener
  door = door_model.of("real", 1.25, 0)
  assert door.closer_moment > 13.0
  cfg = APFConfig().with_changes({"guard.rl_guard_force": 0.0})  # the policy's own commands
  seen = {}
  handoff = DoorOpener.handoff

  def spy(self):
    seen.update(turn=self.angle, path=self.path_angle, handed=handoff(self).angle)
    return handoff(self)

  monkeypatch.setattr(DoorOpener, "handoff", spy)
  passed = run_full("push_ccw", "lever", 1.25, seed=0, cfg=cfg, masks="renderer", door=door,
                    yaw=0.0, policy=Policy.load("artifacts/door_push_ccw.npz"))
  assert passed.success and not passed.collided, passed.task.reason
  # The policy pushed to its open angle; the pass swings on from the path's reading.
  assert seen["turn"] >= Policy.load("artifacts/door_push_ccw.npz").contract.open_angle - 1e-6
  assert seen["path"] is not None and seen["handed"] == seen["path"]
  assert abs(seen["path"] - seen["turn"]) < 0.2


def _unlatch_knob(robot, cfg):
  """ST2's twist on the knob the hand already holds, until it ends: the subtask, its step."""
  from mjxdoor.onboard.apf.grasp_point import Grasp
  from mjxdoor.onboard.apf.st2_unlatch import GraspAndUnlatch
  h = rd.hand_state(rd.Readings.from_robot(robot))
  st2 = GraspAndUnlatch(cfg, HandleType.KNOB, Grasp(h.frames.ee_pos, np.array([-1.0, 0.0, 0.0]),
                                                    0.0, 0.0), 0.0)
  st2.phase, st2.hold = "grasp", h.frames.ee_pos.copy()
  return _run_subtask(robot, st2, 60)


def test_a_stiff_knob_spring_is_turned_past_to_the_stop_and_its_closer_door_read_right():
  """A 1.1 m Push-CW knob door with a 9.7 N·m closer and a 1.1 N·m knob spring (real doors,
  seed 2). The spring alone passes Λ = 0.9 N·m at 35°, short of the 40° that frees the
  latch: read by Λ alone, ST2 stops there and ST3 finds the door blocked both ways. By the
  torque's slope, ST2 turns on to the 70° stop. Held against that spring and the closer, the
  hand's heading then lags the leaf: ST3 reads the turn with the grasp's twist."""
  from mjxdoor import door_model, kinematics
  door = door_model.of("real", 1.1, 2)
  assert door.closer_moment > 9.0 and door.handle_spring * np.radians(40) > 1.0

  def latched_knob_door():
    robot = SimRobot(SimRobot.st4(1.1, 0.0, "push_cw", "knob", door=door).cfg.replace(latched=True),
                     mechanisms=True)  # the latch lets go past 40°
    kinematics.place_for_grasp(robot.m, robot.d, 0.0, -1)
    return robot

  base = APFConfig()
  by_threshold = base.with_changes({"st2.unlatch_stop_stiffness": 1e-3})  # any rise will do
  robot = latched_knob_door()
  st2, step = _unlatch_knob(robot, by_threshold)
  assert step.status == DONE and robot.latched  # "to its stop": the spring, not the stop
  assert st2.result_turn < np.radians(40)

  robot = latched_knob_door()
  st2, step = _unlatch_knob(robot, base)
  assert step.status == DONE and not robot.latched, step.note
  assert st2.result_turn > np.radians(60)
  st3, step = _explore(robot)
  assert step.status == DONE, step.note
  assert opening_type(st3.psi_x, st3.psi_y) is OpeningType.PUSH_CW
  heading = st3.arc.angle(rd.hand_state(rd.Readings.from_robot(robot)).rot_door)
  leaf = -robot.door_angle()  # clockwise
  assert abs(st3.turn - leaf) < 0.5 * abs(heading - leaf)  # nearer the leaf than the heading


def test_on_a_knob_door_the_hand_turns_no_faster_than_the_leaf():
  """A 0.75 m Push-CW knob door with a closer (real doors, seed 0). Paced by the arc's
  radius, which reads short early on (0.58 m of 0.69), the hand turned ahead of the leaf and
  the wrist swung onto the latch-side jamb 3 s into ST4. On a knob the turn is paced by
  ``st4.knob_turn_radius``; the knob's grasp lets the leaf carry the hand round."""
  from mjxdoor import door_model
  cfg = APFConfig()
  assert cfg.st4.turn_radius(0.6, "knob") == cfg.st4.knob_turn_radius
  assert cfg.st4.turn_radius(0.6, "lever") == cfg.st4.turn_radius(0.6, "bar") == 0.6
  door = door_model.of("real", 0.75, 0)
  # Through the first 7 s of ST4, where the wrist passes the jamb.
  paced = run_full("push_cw", "knob", 0.75, seed=0, masks="renderer", door=door, max_time=28.0)
  assert [r.name for r in paced.task.records][-1] == "ST4" and not paced.collided
  ahead = run_full("push_cw", "knob", 0.75, seed=0, masks="renderer", door=door, max_time=28.0,
                   cfg=cfg.with_changes({"st4.knob_turn_radius": 0.01}))
  assert ahead.collided


def test_a_narrow_knob_door_is_grasped_turned_so_the_wrist_clears_the_latch_jamb():
  """A 0.9 m Push-CW knob door with a closer (real doors, seed 2). A knob is held nearer the
  leaf's edge than a lever's grip: grasped at the lever's ``st2.grasp_yaw`` (0.45 rad), the
  wrist touched the latch-side jamb 2 s into ST4 and the run failed. A knob is grasped at
  ``st2.knob_grasp_yaw``."""
  from mjxdoor import door_model
  cfg = APFConfig()
  assert cfg.st2.grasp_yaw_for("knob") == cfg.st2.knob_grasp_yaw > cfg.st2.grasp_yaw
  assert cfg.st2.grasp_yaw_for("lever") == cfg.st2.grasp_yaw_for("bar") == cfg.st2.grasp_yaw
  door = door_model.of("real", 0.9, 2)
  assert door.closer_moment > 0.0
  r = run_full("push_cw", "knob", 0.9, seed=2, masks="renderer", door=door)
  assert r.success and not r.collided, r.task.reason


def test_driving_on_toward_a_shut_door_the_robot_stops_short_of_it():
  """A closer shut the leaf while the base lined up (an RL ST4's 0.9 m Push-CW door in
  ``mjxdoor compare``): DRIVE watches its lane with the LiDAR and stops before the folded
  gripper reaches the leaf. Blind, it drives on into it."""
  from mjxdoor import robot_spec as rs, scene
  from mjxdoor.onboard.apf import base_planner
  from mjxdoor.onboard.apf.pass_through import Drive

  def drive(watch: bool):
    line = base_planner.pass_line(-1)
    cfg = scene.SceneConfig(width=0.9, opening=OpeningType.PUSH_CW, handle=HandleType.LEVER,
                            base_pose=(-1.3, line, 0.0), latched=True, grasped=False,
                            finger_joints=True, hand_contacts=True)
    robot = SimRobot(cfg, mechanisms=True)
    d = Drive(APFConfig(), rd.Readings.from_robot(robot), +1, -1)
    peak = 0.0
    for _ in range(40):
      r = rd.Readings.from_robot(robot)
      step = d(r, robot.lidar_scan() if watch else None)
      robot.command(step.command.joint_velocity, step.command.v, step.command.omega)
      robot.step()
      peak = max(peak, robot.wrist_peaks()[0])
      if step.status != "running" or robot.collided:
        break
    return step, robot, peak

  step, robot, peak = drive(watch=True)
  assert step.status == FAILED and "blocked" in step.note, step.note
  for _ in range(5):  # the drivers ramp the base down
    robot.command(np.zeros(7), 0.0, 0.0)
    robot.step()
  assert not robot.collided and peak < 20.0 and robot.door_angle() == pytest.approx(0.0, abs=1e-3)
  from mjxdoor.onboard.apf import arm_model
  assert robot.odometry()[0][0] + arm_model.HOME_REACH < -rs.WALL_THICKNESS / 2
  _, blind, blind_peak = drive(watch=False)
  assert blind.collided or blind_peak > 90.0


def test_the_lidar_sees_a_released_closer_leaf_swing_shut_and_st4_says_so():
  """A 1.1 m Pull-CCW lever door with a 13.8 N·m closer (real doors, seed 0): let go at 52°,
  the leaf is shut 3.6 s later, before the hand is round its edge (docs/FINDINGS.md). The
  LiDAR follows the leaf to within 2° and ST4 fails by that name, not with the push from
  inside sweeping an empty arc for 8 s ("the push never met the leaf")."""
  from mjxdoor import door_model, scene
  from mjxdoor.onboard.apf import leaf_scan
  door = door_model.of("real", 1.1, 0)
  assert door.closer_moment > 10.0
  kind = OpeningType.PULL_CCW
  seen = []

  def watch(robot, t):
    hinge = robot.d.xanchor[scene.JointIndex.of(robot.m).hinge_joint][:2]
    points = leaf_scan.scan_points_door(*robot.lidar_scan(), robot.odometry()[0])
    angle = leaf_scan.leaf_angle(points, hinge, (0.0, -kind.psi_y), kind.psi_x * kind.psi_y, 1.1)
    if angle is not None and robot.door_angle() > 0.02:
      seen.append((angle, robot.door_angle()))

  res = run_full("pull_ccw", "lever", 1.1, seed=0, masks="renderer", door=door, on_step=watch,
                 cfg=RELEASE)
  assert not res.success and not res.collided
  assert "swung shut" in res.task.reason and "3." in res.task.reason, res.task.reason
  assert len(seen) >= 30 and max(b for _, b in seen) > np.radians(50.0)
  assert max(abs(a - b) for a, b in seen) < np.radians(2.0)


def test_after_a_policy_pull_the_lidar_measures_the_leaf_and_sees_a_closer_shut_it(monkeypatch):
  """The generalist's pull of the 1.1 m Pull-CCW lever door (seed 0, a closer) bends the grasp
  point's path, and the hinge fitted to it reads the leaf 1.3 m wide. Watched about that
  hinge, the leaf the closer shut went unseen and ST4 blamed the width ("the push never met
  the leaf"). Measured by the LiDAR as the hand lets go (``leaf_scan.leaf_line``), it is seen
  shut."""
  from mjxdoor import door_model
  from mjxdoor.onboard.apf import leaf_scan
  from mjxdoor.sim.compare import GENERALIST
  door, policy = door_model.of("real", 1.1, 0), Policy.load(GENERALIST)
  assert door.closer_moment > 10.0
  seen = run_full("pull_ccw", "lever", 1.1, seed=0, masks="renderer", policy=policy, door=door,
                  cfg=RELEASE)
  assert "the leaf swung shut" in seen.task.reason, seen.task.reason
  monkeypatch.setattr(leaf_scan, "leaf_line", lambda *args: None)
  blind = run_full("pull_ccw", "lever", 1.1, seed=0, masks="renderer", policy=policy, door=door,
                  cfg=RELEASE)
  assert "the push never met the leaf (its estimate, 1.3" in blind.task.reason, blind.task.reason


def test_mjxdoor_apf_runs_st4_by_the_shipped_generalist_unless_told_another(monkeypatch):
  from mjxdoor import cli
  from mjxdoor.onboard import Policy
  from mjxdoor.sim import apf_full
  from mjxdoor.sim.compare import GENERALIST
  seen = []

  class Stop(Exception):
    pass

  def fake_run_full(*a, policy=None, **kw):
    seen.append(policy)
    raise Stop

  monkeypatch.setattr(apf_full, "run_full", fake_run_full)
  for extra, want in (([], GENERALIST), (["--policy", "tests/fixtures/door_any_signs.npz"],
                                          "tests/fixtures/door_any_signs.npz")):
    with pytest.raises(Stop):
      cli.main(["apf", "--st4", "rl", "--door", "pull_cw", *extra])
    assert seen[-1].metadata == Policy.load(want).metadata
  assert GENERALIST.name == "door_any.npz" and GENERALIST.exists()


def _blocked_run(opening: str, handle: str, width: float, closer_above: float, **kw):
  """The whole task on a real door of seed 0 whose closer is stronger than ``closer_above``
  (N·m): the result, each subtask's note, and the simulated robot. It must succeed."""
  from mjxdoor import door_model
  door = door_model.of("real", width, 0)
  assert door.closer_moment > closer_above
  robots = []
  r = run_full(opening, handle, width, seed=0, masks="renderer", door=door,
               on_step=lambda robot, t: robots or robots.append(robot), **kw)
  assert r.success and not r.collided, r.task.reason
  return r, {rec.name: rec.note for rec in r.task.records}, robots[0]


def test_the_base_holds_a_closer_pull_door_open_and_backs_through():
  """A 1.1 m Pull-CCW lever door with a 13.8 N·m closer (real doors, seed 0). Let go at the
  pull's end (52°), its leaf was shut 3.6 s later, before the hand was round its edge. Now the
  hand swings it on to 85° while the base comes round to block it, lets go, and the base backs
  through with the leaf resting on its side, pressing it gently."""
  from mjxdoor import robot_spec as rs
  r, notes, robot = _blocked_run("pull_ccw", "lever", 1.1, closer_above=13.0)
  assert "held open by the base" in notes["ST4"] and "backed through" in notes["PASS"]
  assert 1.0 < robot.leaf_on_base_peak < 0.5 * rs.LEAF_ON_BASE_MAX_FORCE
  assert r.max_clear_width > rs.ROBOT_WIDTH + 0.2


def test_the_base_holds_a_closer_bar_door_open_with_the_rigid_grasps_gentler_swing():
  """A 0.9 m Pull-CW bar door with a closer (real doors, seed 0). A bar's rigid grasp stalls
  the swing near 70°: the hand swings the leaf to 68° while the base turns, at the holding
  limit, 70° round, and stops against the leaf; let go, the leaf stays on the base."""
  from mjxdoor import robot_spec as rs
  r, notes, robot = _blocked_run("pull_cw", "bar", 0.9, closer_above=9.0)
  assert "door at 68°" in notes["ST4"] and "held open by the base" in notes["ST4"]
  assert "backed through" in notes["PASS"]
  assert 1.0 < robot.leaf_on_base_peak < rs.LEAF_ON_BASE_MAX_FORCE


def test_a_leaf_the_base_does_not_hold_fails_the_block_by_the_lidar(monkeypatch):
  """Let go before the base has turned round to its block pose (1 s of settling), the bar door's
  leaf swings shut past the base, and ST4 says so, instead of handing a shut door to the pass."""
  import dataclasses
  from mjxdoor import door_model
  from mjxdoor.onboard.apf import leaf_block
  hasty = dataclasses.replace(leaf_block.RIGID, settle_time=1.0)
  monkeypatch.setattr(leaf_block, "swing_for", lambda handle: hasty)
  r = run_full("pull_cw", "bar", 0.9, seed=0, masks="renderer",
               door=door_model.of("real", 0.9, 0))
  st4 = next(rec for rec in r.task.records if rec.name == "ST4")
  assert st4.outcome == "failed" and "did not come to rest on the base" in st4.note, st4.note


def _generalists_pull_of_the_09m_lever_door(**kw):
  from mjxdoor import door_model
  from mjxdoor.sim.compare import GENERALIST
  door = door_model.of("real", 0.9, 0)
  assert door.closer_moment > 10.0
  return run_full("pull_ccw", "lever", 0.9, seed=0, masks="renderer",
                  policy=Policy.load(GENERALIST), door=door, **kw)


def test_after_a_policys_pull_the_lidar_says_whether_the_swing_reached_the_block():
  """After the generalist's pull of the 0.9 m Pull-CCW lever door (seed 0, a closer) its grip
  has slid along the lever: swung on, the hand lags its target by 0.13 m, yet the leaf stands
  at 81°, past the base's corner (the LiDAR: 79°). The block goes on, and the base holds it."""
  from mjxdoor.sim.compare import GENERALIST
  _, notes, robot = _blocked_run("pull_ccw", "lever", 0.9, closer_above=10.0,
                                 policy=Policy.load(GENERALIST))
  assert "held open by the base" in notes["ST4"] and robot.leaf_on_base_peak > 1.0


def test_short_of_the_block_the_hand_lets_go_where_the_leaf_is_and_goes_round(monkeypatch):
  """Where the leaf stands short of the base's corner (here: any leaf short of 30° past the
  swing, on the same door), the hand lets go where it is, at 75–78° by the hand's turn, and
  goes round to push it on from inside, as without the block; here the closer shuts the leaf
  first, and ST4 says so."""
  from mjxdoor.onboard.apf import leaf_block
  monkeypatch.setattr(leaf_block, "PAST_CORNER", np.radians(-30.0))
  r = _generalists_pull_of_the_09m_lever_door()
  import re
  let_go = re.search(r"swung shut .* after the hand let go at (\d+)°", r.task.reason)
  assert let_go and 70 <= int(let_go.group(1)) < 85, r.task.reason
