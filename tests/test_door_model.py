"""Real doors (``mjxdoor.door_model``) and the drivers' limits (``onboard.drive_limits``):
drawn within their sources' ranges, the same arithmetic in numpy and jax, and felt by the
simulated robot (a closer shuts a released door; a joint speeds up no faster than its limit)."""
import mjxdoor  # noqa: F401  (sets the XLA CPU flag before jax)

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxdoor import door_model as dm
from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.onboard import drive_limits
from mjxdoor.sim.robot import SimRobot


def _draws(n=4000, seed=0):
  rng = np.random.default_rng(seed)
  widths = rng.uniform(*rs.SUPPORTED_DOOR_WIDTHS, n)
  u = rng.uniform(size=(dm.UNIFORMS, n))
  return widths, u, np.stack(dm.from_uniform(u, widths, xp=np))


def test_real_doors_lie_within_their_sources_ranges():
  widths, _, doors = _draws()
  d = dict(zip(dm.FIELDS, doors))
  assert d["areal_density"].min() >= dm.AREAL_DENSITY_RANGE[0]
  assert d["areal_density"].max() <= dm.AREAL_DENSITY_RANGE[1]
  assert dm.HINGE_DAMPING_RANGE[0] <= d["hinge_damping"].min() <= d["hinge_damping"].max() <= dm.HINGE_DAMPING_RANGE[1]
  closer = d["closer_moment"] > 0
  assert 0.45 < closer.mean() < 0.55  # half the doors have one
  assert (d["closer_damping"][~closer] == 0).all() and (d["closer_damping"][closer] > 0).all()
  # A closer is never weaker than EN 1154's smallest size, and never stronger than its leaf's.
  mass = dm.leaf_mass(widths, d["areal_density"])
  size = np.maximum(np.searchsorted(dm.EN1154_MAX_WIDTH, widths - 1e-9),
                    np.searchsorted(dm.EN1154_MAX_MASS, mass - 1e-9)).clip(max=6)
  own = np.asarray(dm.EN1154_CLOSING_MOMENT)[size]
  assert (d["closer_moment"][closer] <= own[closer] + 1e-9).all()
  assert d["closer_moment"][closer].min() >= 9.0 - 1e-9
  # Every door opens within the accessible force at the handle (BS 8300: 30 N), closer and
  # friction included, and a door with a closer needs far more than one without.
  force = (d["closer_moment"] + d["hinge_friction"]) / dm.handle_radius(widths)
  assert force.max() <= dm.ACCESSIBLE_OPENING_FORCE + 1e-6
  assert np.median(force[closer]) > 5 * np.median(force[~closer])
  # The handle's spring resists 0.5-2 N·m at the unlatch angle.
  moment = d["handle_spring"] * rs.LEVER_UNLATCH_ANGLE
  assert moment.min() >= 0.5 - 1e-9 and moment.max() <= 2.0 + 1e-9


def test_numpy_jax_and_floats_draw_the_same_door():
  widths, u, doors = _draws(64)
  in_jax = np.stack([np.asarray(x) for x in dm.from_uniform(jnp.asarray(u), jnp.asarray(widths), xp=jnp)])
  np.testing.assert_allclose(in_jax, doors, rtol=2e-5, atol=1e-5)
  for i in range(0, 64, 7):
    one = dm.from_uniform([float(x) for x in u[:, i]], float(widths[i]))
    np.testing.assert_allclose(one, doors[:, i], rtol=1e-9)
  assert dm.of("real", 0.9, 3) == dm.of("real", 0.9, 3) != dm.of("real", 0.9, 4)
  assert dm.of("fixed", 0.9, 3) == dm.FIXED


def test_the_closer_torque_closes_resists_closing_and_backchecks():
  m0, c = 12.0, 10.0
  assert dm.hinge_torque(0.0, 0.0, m0, c) == pytest.approx(-m0)
  assert dm.hinge_torque(np.pi / 2, 0.0, m0, c) == pytest.approx(-m0 / 3)
  # Closing at 1 rad/s, the valve pushes back; opening slowly before 70°, nothing extra.
  assert dm.hinge_torque(0.5, -1.0, m0, c) == pytest.approx(-dm.closer_moment_at(0.5, m0) + c)
  assert dm.hinge_torque(0.5, 1.0, m0, c) == pytest.approx(-dm.closer_moment_at(0.5, m0))
  assert dm.hinge_torque(np.radians(88), 1.0, m0, c) == pytest.approx(-dm.closer_moment_at(np.radians(88), m0) - c)
  assert dm.hinge_torque(0.5, 1.0, 0.0, 0.0) == 0.0


def test_bad_door_inputs_are_named():
  with pytest.raises(ValueError, match="closer_moment -1.0 must be >= 0"):
    dm.DoorDynamics(closer_moment=-1.0)
  with pytest.raises(ValueError, match="hinge_damping must be a finite number"):
    dm.DoorDynamics(hinge_damping=float("nan"))
  with pytest.raises(ValueError, match="unknown door dynamics 'oak'"):
    dm.of("oak", 0.9, 0)
  import envs.registry
  with pytest.raises(ValueError, match="unknown door dynamics 'oak'"):
    envs.registry.config("door_push_ccw", **{"doors.dynamics": "oak"})
  with pytest.raises(ValueError, match="door must be a door_model.DoorDynamics"):
    scene.SceneConfig(door=(12.0, 0.0))


def _released(door, angle=0.8):
  """A robot at rest in front of a door standing open at ``angle``, nothing holding it."""
  cfg = scene.SceneConfig(width=0.9, latched=False, grasped=False, finger_joints=False, door=door)
  robot = SimRobot(cfg, lidar_noise_std=0.0)
  robot.d.qpos[robot.hinge_q] = angle
  mujoco.mj_forward(robot.m, robot.d)
  return robot


def test_a_closer_swings_a_released_door_shut_and_a_plain_door_stays_open():
  with_closer = dm.DoorDynamics(areal_density=12.0, closer_moment=15.0, closer_damping=12.0,
                                hinge_friction=2.0)
  robot = _released(with_closer)
  angles = []
  for _ in range(40):  # 8 s
    robot.step()
    angles.append(robot.door_angle())
  assert angles[-1] < 0.05 and np.all(np.diff(angles) <= 1e-3), np.round(angles, 4)
  # The valve keeps it slow: from 0.8 rad it takes seconds, not a slam (EN 1154: 3-7 s from 90°).
  assert angles[4] > 0.4
  plain = _released(dm.FIXED)
  for _ in range(40):
    plain.step()
  assert plain.door_angle() > 0.75


def test_the_scene_carries_the_doors_hinge_mass_and_handle_spring():
  door = dm.DoorDynamics(areal_density=15.0, hinge_damping=3.5, hinge_friction=1.5, handle_spring=2.5)
  m = scene.load_model(scene.SceneConfig(width=1.1, door=door))
  hinge = m.joint("door_hinge")
  assert m.dof_damping[hinge.dofadr[0]] == pytest.approx(3.5)
  assert m.dof_frictionloss[hinge.dofadr[0]] == pytest.approx(1.5)
  assert m.jnt_stiffness[m.joint("handle_joint").id] == pytest.approx(2.5)
  assert m.body_mass[m.body("door").id] == pytest.approx(dm.leaf_mass(1.1, 15.0), rel=1e-5)


def test_the_drivers_ramp_at_the_acceleration_limits_in_numpy_and_jax():
  rng = np.random.default_rng(1)
  current = drive_limits.clip_to_limits(rng.uniform(-2, 2, 9))
  target = drive_limits.clip_to_limits(rng.uniform(-2, 2, 9))
  dt = 0.2 / 15
  sent = drive_limits.ramp(current, target, dt)
  assert np.all(np.abs(sent - current) <= drive_limits.MAX_ACCELERATION * dt + 1e-12)
  assert np.all(np.abs(drive_limits.clip_to_limits(np.full(9, 9.0))) <= drive_limits.MAX_VELOCITY)
  np.testing.assert_allclose(np.asarray(drive_limits.ramp(jnp.asarray(current), jnp.asarray(target), dt, jnp)),
                             sent, rtol=1e-6, atol=1e-6)
  # Far enough away, every axis moves by exactly its limit; close, it arrives.
  far = drive_limits.ramp(np.zeros(9), np.full(9, 100.0), dt)
  np.testing.assert_allclose(far, drive_limits.MAX_ACCELERATION * dt)
  np.testing.assert_allclose(drive_limits.ramp(target, target, dt), target)


def test_the_simulated_robot_speeds_a_joint_up_no_faster_than_its_limit():
  robot = SimRobot.st4(0.9, 0.0)
  want = np.zeros(7)
  want[4] = 1.2  # a small actuator: 10 rad/s² -> 0.12 s to reach 1.2 rad/s
  want[0] = 1.2  # a large one: 5.2 rad/s² -> 1.04 rad/s after one 0.2 s period
  robot.command(want, 0.0, 0.0)
  robot.step()
  ctrl = robot.d.ctrl[robot.arm_act]
  assert ctrl[0] == pytest.approx(5.2 * 0.2, rel=1e-6) and ctrl[4] == pytest.approx(1.2)
  robot.step()
  assert robot.d.ctrl[robot.arm_act][0] == pytest.approx(1.2)
  # The base's wheels push with their traction limit at most.
  base_x = robot.m.actuator("act_base_x").id
  assert robot.m.actuator_forcerange[base_x, 1] == pytest.approx(rs.BASE_MAX_FORCE)
  assert 100 < rs.BASE_MAX_FORCE < 200
