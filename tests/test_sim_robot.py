"""The simulated robot (MuJoCo C) matches the MJX environment, and runs exported policies."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjxdoor import door_model
from mjxdoor.onboard import Policy, bench, layout
from mjxdoor.onboard.apf.readings import Readings
from mjxdoor.sim import run_policy
from mjxdoor.sim.robot import SimRobot
from mjxdoor import program_cache

LIDAR_TOL = 0.02  # m, plus LIDAR_RTOL of the range: 0.5° beams in both, sampled 0.25° apart,
LIDAR_RTOL = 0.03  # and at grazing incidence a wall's range changes fast with the angle
STATE_TOL = 2e-3  # float32 MJX vs float64 C kinematics of the same start


@pytest.mark.parametrize("width, yaw", [(0.8, -0.25), (1.3, 0.2)])
def test_robot_observation_matches_the_environment_at_the_start(width, yaw):
  env = envs.make("door_push_ccw",
                  observation={"lidar_noise_std": 0.0, "lidar_rays_per_sector": 18})
  state = program_cache.jit(env.reset_to)(jax.random.PRNGKey(0), width, yaw, jnp.asarray([1.0, 1.0]))
  robot = SimRobot.st4(width, yaw, "push_ccw", lidar_noise_std=0.0)
  sim_obs = run_policy.observe(robot)
  env_obs = np.asarray(state.obs)
  for name, sl in layout.OBS_SLICES.items():
    tol = LIDAR_TOL if name == "lidar" else STATE_TOL
    if name == "joint_effort":
      tol = 0.05  # N·m: servo forces settle within the first physics step
    rtol = LIDAR_RTOL if name == "lidar" else 0.0
    np.testing.assert_allclose(sim_obs[sl], env_obs[sl], atol=tol, rtol=rtol, err_msg=name)


def test_wrist_sensor_is_gravity_compensated_at_rest():
  robot = SimRobot.st4(1.0, 0.0)
  force, torque = robot.wrist_wrench()
  assert np.linalg.norm(force) < 1.0 and np.linalg.norm(torque) < 0.2


def test_pushing_the_handle_is_felt_by_the_wrist_sensor():
  robot = SimRobot.st4(1.0, 0.0)
  robot.command(np.zeros(7), 0.3, 0.0)  # drive into the door with the hand welded to it
  robot.step()
  force, torque = robot.wrist_wrench()
  assert np.linalg.norm(force) > 5.0
  assert robot.door_angle() > 0.01
  # The sensor's stream within the period peaks at least as high as its last sample, and
  # the readings carry those peaks to the safety monitor.
  peak_force, peak_torque = robot.wrist_peaks()
  assert peak_force >= np.linalg.norm(force) and peak_torque >= np.linalg.norm(torque)
  r = Readings.from_robot(robot)
  assert (r.peak_force, r.peak_torque) == (peak_force, peak_torque)


def test_run_policy_reports_the_interaction_metrics():
  result = run_policy.run_episode(bench.random_policy(), 1.0, 0.0, steps=5)
  for v in (result.peak_force, result.mean_force, result.mean_joint_effort, result.mean_joint_acc):
    assert np.isfinite(v) and v >= 0
  assert result.peak_force >= result.mean_force
  assert 1 <= result.steps <= 5
  assert "wrist force" in result.summary()


def test_on_the_c_robot_a_collision_after_opening_fails_the_episode_only_when_asked():
  """The C robot's episode judges as the environment does: the base driven on at full speed
  opens the door past a tiny ``success_width`` and then strikes it."""
  bias = np.zeros(layout.ACTION_SIZE)
  bias[7] = 3.0  # tanh(3) ≈ 1: the base drives on at full speed, the arm holds still
  barging = Policy([], (np.zeros((layout.OBS_SIZE, layout.ACTION_SIZE)), bias),
                   np.zeros(layout.OBS_SIZE), np.ones(layout.OBS_SIZE), {})
  # (No monitor: at full speed the base's push passes its 90 N, as in the MJX twin.)
  kept, revoked = (run_policy.run_episode(barging, 0.9, 0.0, steps=10, success_width=0.05,
                                          collision_revokes_success=flag, monitor=None)
                   for flag in (False, True))
  assert kept.collided and revoked.collided and kept.time_to_open_s is not None
  assert kept.success and not revoked.success


def test_on_the_c_robot_the_opened_door_is_held_before_the_episode_is_judged():
  """As in the environment: past the open angle the policy's commands end and the robot
  holds the door ``hold_time`` more (whole periods), its drivers ramping it to rest; 0
  judges the episode at the open angle."""
  bias = np.zeros(layout.ACTION_SIZE)
  bias[7] = 1.0  # the base drives into the door at tanh(1) of its speed, the arm still
  pushing = Policy([], (np.zeros((layout.OBS_SIZE, layout.ACTION_SIZE)), bias),
                   np.zeros(layout.OBS_SIZE), np.ones(layout.OBS_SIZE), {})
  def run(open_angle, hold_time):
    return run_policy.run_episode(pushing, 0.9, 0.0, steps=20, success_width=0.05,
                                  open_angle=open_angle, monitor=None, door=door_model.FIXED,
                                  hold_time=hold_time)
  at_once, held = run(0.6, 0.0), run(0.6, 0.6)
  assert at_once.success and held.success and not held.collided
  assert held.steps == at_once.steps + 3
  assert held.final_angle > at_once.final_angle + 0.1  # the leaf swings on as the base stops
  # Further open, the base coasting to rest strikes the leaf: judged at the open angle that
  # is a success, held it is not.
  at_once, held = run(0.8, 0.0), run(0.8, 0.6)
  assert at_once.success and not at_once.collided
  assert held.collided and not held.success and held.steps < at_once.steps + 3
  with pytest.raises(ValueError, match="hold_time -0.2 s must be >= 0"):
    run(0.6, -0.2)


def test_run_policy_writes_a_video(tmp_path):
  out = tmp_path / "episode.gif"
  result = run_policy.run_episode(bench.random_policy(), 1.0, 0.0, steps=3, video=out)
  from PIL import Image
  with Image.open(out) as gif:
    assert gif.n_frames == result.steps + 1 and gif.size == (640, 480)


def test_a_closer_shuts_a_released_leaf_and_the_latch_catches_it_again():
  # A 0.9 m Pull-CCW lever door with a closer, let go of 0.3 rad open: the leaf shuts and
  # the bolt springs back into the strike, so the door must be unlatched again. Held
  # turned past its unlatch angle, the handle keeps the bolt in and the leaf free.
  import mujoco

  from mjxdoor.sim.robot import RELATCH_ANGLE
  door = door_model.of("real", 0.9, 0)
  assert door.closer_moment > 0.0
  for held, latches in ((0.0, True), (np.radians(50.0), False)):
    robot = SimRobot(SimRobot.st4(0.9, 0.0, "pull_ccw", "lever", door=door).cfg.replace(
        grasped=False), mechanisms=True)
    m, d = robot.m, robot.d
    if held:  # as a hand would: the handle cannot spring back below ``held``
      handle = m.joint("handle_joint").id
      m.jnt_range[handle, 0] = d.qpos[m.jnt_qposadr[handle]] = held
    d.qpos[robot.hinge_q] = 0.3
    mujoco.mj_forward(m, d)
    assert not robot.latched
    for _ in range(40):
      robot.step()
    assert abs(robot.door_angle()) < RELATCH_ANGLE, robot.door_angle()
    assert robot.latched == latches
