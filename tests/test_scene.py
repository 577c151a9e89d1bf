"""The world model: one MJCF for MuJoCo C and MJX, with the figures of ROBOT.md."""
import math

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard import spatial


@pytest.mark.parametrize("opening", list(OpeningType))
@pytest.mark.parametrize("handle", list(HandleType))
def test_every_scene_loads_in_c_and_mjx(opening, handle):
  m = scene.load_model(scene.SceneConfig(opening=opening, handle=handle, width=0.9))
  assert m.npair == scene.num_contact_pairs() == 20
  assert m.nmat > 0  # mjx.ray needs a material
  for g in range(m.ngeom):
    if m.geom_group[g] in (scene.OBSTACLE_GROUP, scene.ROBOT_GROUP):
      assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0  # only explicit pairs collide
  mjx.put_model(m)


def test_arm_kinematics_limits_and_home_pose():
  m = scene.load_model(scene.SceneConfig(base_pose=(0, 0, 0)))
  for j in rs.GEN3_JOINTS:
    jid = m.joint(j.name).id
    assert bool(m.jnt_limited[jid]) == (j.limit is not None)
    if j.limit is not None:
      np.testing.assert_allclose(m.jnt_range[jid], [-j.limit, j.limit])
    a = m.actuator(f"act_{j.name}").id
    np.testing.assert_allclose(m.actuator_ctrlrange[a], [-j.max_velocity, j.max_velocity], rtol=1e-6)
    np.testing.assert_allclose(m.actuator_forcerange[a], [-j.max_torque, j.max_torque])
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  mujoco.mj_kinematics(m, d)
  arm_base = d.xpos[m.body("arm_base").id]
  tool = d.xpos[m.body("gripper").id] - arm_base
  np.testing.assert_allclose(tool, [0.457, 0.0, 0.434], atol=0.005)  # ROBOT.md's home pose
  ee = d.site_xmat[m.site("ee").id].reshape(3, 3)
  np.testing.assert_allclose(ee, np.eye(3), atol=0.02)  # ee frame: x forward, z up at home
  arm_mass = sum(m.body_mass[m.body(b).id] for b in scene.ARM_BODIES)
  assert 6.0 < arm_mass < 7.0


@pytest.mark.parametrize("opening", list(OpeningType))
def test_opening_types_swing_the_right_way(opening):
  """Opening the hinge moves the handle to +x for push, −x for pull, and to ψy·y."""
  cfg = scene.SceneConfig(opening=opening, latched=False, width=1.0)
  m = scene.load_model(cfg)
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  mujoco.mj_kinematics(m, d)
  p0 = d.site_xpos[m.site("grasp_target").id].copy()
  d.qpos[m.jnt_qposadr[m.joint("door_hinge").id]] = 0.5
  mujoco.mj_kinematics(m, d)
  p1 = d.site_xpos[m.site("grasp_target").id]
  assert np.sign(p1[0] - p0[0]) == opening.psi_x
  assert np.sign(p1[1] - p0[1]) == opening.psi_y
  leaf = d.geom_xpos[m.geom("leaf").id]
  assert abs(leaf[1]) < 0.5  # leaf still within the doorway span


def test_latch_holds_the_door_and_releases():
  for latched, moves in ((True, False), (False, True)):
    m = scene.load_model(scene.SceneConfig(latched=latched, base_pose=(-2.0, 0, 0)))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    hinge = m.jnt_dofadr[m.joint("door_hinge").id]
    for _ in range(100):
      d.qfrc_applied[hinge] = 20.0  # a firm push on the leaf
      mujoco.mj_step(m, d)
    angle = d.qpos[m.jnt_qposadr[m.joint("door_hinge").id]]
    assert (angle > 0.05) == moves, (latched, angle)


def test_weld_relpose_holds_the_hand_where_it_is():
  m = scene.load_model(scene.SceneConfig(grasped=True, latched=False, base_pose=(-0.7, -0.3, 0.2)))
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  mujoco.mj_forward(m, d)
  e = m.eq("grasp").id
  h, g = m.eq_obj1id[e], m.eq_obj2id[e]
  m.eq_data[e, 3:10] = spatial.weld_relpose(
      d.xpos[h], d.xmat[h].reshape(3, 3), d.xquat[h], d.xpos[g], d.xmat[g].reshape(3, 3),
      d.xquat[g], m.eq_data[e, :3])
  mujoco.mj_forward(m, d)
  rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
  assert rows.sum() >= 6
  np.testing.assert_allclose(d.efc_pos[rows], 0.0, atol=1e-9)


@pytest.mark.parametrize("width", [0.75, 1.0, 1.5])
def test_clear_width_formula(width):
  assert rs.clear_width(width, 0.0) == pytest.approx(0.0)
  assert rs.clear_width(width, math.pi / 2) == pytest.approx(width - rs.DOOR_THICKNESS)
  angles = np.linspace(0, math.pi / 2, 50)
  clear = rs.clear_width(width, angles, xp=np)
  assert np.all(clear >= 0) and np.all(np.diff(clear) >= 0)
  assert np.all(np.diff(clear[clear > 0]) > 0)


def test_bad_scene_values_are_rejected():
  with pytest.raises(ValueError, match="width"):
    scene.SceneConfig(width=-1.0)
  with pytest.raises(ValueError, match="opening type"):
    scene.SceneConfig(opening="sideways")
  with pytest.raises(ValueError, match="handle type"):
    scene.SceneConfig(handle="rope")
  with pytest.raises(ValueError, match="timestep"):
    scene.PhysicsConfig(timestep=1.0)



def _robot_near_wall(clearance: float, gap: float):
  """A C robot whose closest part stands ``gap`` (m) in front of the wall beside the doorway."""
  from mjxdoor.sim.robot import SimRobot
  cfg = scene.SceneConfig(width=0.9, base_pose=(-1.5, 0.8, 0.0), clearance=clearance)
  robot = SimRobot(cfg)
  m, d = robot.m, robot.d
  parts = [m.geom(n).id for n in scene.ROBOT_COLLISION_GEOMS]
  walls = [m.geom(n).id for n in ("wall_left", "wall_right")]
  dist = min(mujoco.mj_geomDistance(m, d, p, w, 2.0, None) for p in parts for w in walls)
  d.qpos[robot.base_q[0]] += dist - gap
  mujoco.mj_forward(m, d)
  return robot


@pytest.mark.parametrize("clearance, collides", [(0.0, False), (0.02, True)])
def test_the_safety_envelope_judges_a_near_miss_alike_in_c_and_mjx(clearance, collides):
  robot = _robot_near_wall(clearance, gap=0.01)  # 1 cm from the wall, touching nothing
  m, d = robot.m, robot.d
  assert m.npair == scene.num_contact_pairs() == 20  # the envelope replaces, adds no pair
  mx = jax.jit(mjx.forward)(mjx.put_model(m), mjx.put_data(m, d))
  c_dist = d.contact.dist[:d.ncon].copy()
  assert robot._contacts() == (collides, 0.0)  # pylint: disable=protected-access
  robot.step()
  assert robot.collided is collides
  mjx_dist = np.asarray(mx._impl.contact.dist)  # pylint: disable=protected-access
  assert bool(np.any(mjx_dist < 0)) is collides
  if collides:  # both simulators see the envelope 1 cm deep in the wall
    assert np.allclose(c_dist, -0.01, atol=1e-3)
    assert np.allclose(mjx_dist[mjx_dist < 0], -0.01, atol=1e-3)
  pairs = [{m.geom(m.pair_geom1[i]).name, m.geom(m.pair_geom2[i]).name} for i in range(m.npair)]
  against_obstacles = [p - set(scene.OBSTACLE_GEOMS) for p in pairs if p & set(scene.OBSTACLE_GEOMS)]
  own = [p for p in pairs if not p & set(scene.OBSTACLE_GEOMS)]
  assert len(against_obstacles) == 17 and len(own) == 3
  assert not any(g.endswith(scene.ENVELOPE_SUFFIX) for p in own for g in p)  # the true shapes
  assert all(g.endswith(scene.ENVELOPE_SUFFIX) for (g,) in against_obstacles) is collides
  assert m.body_subtreemass[0] == pytest.approx(
      scene.load_model(scene.SceneConfig(width=0.9)).body_subtreemass[0])  # massless


def test_a_bad_envelope_is_refused():
  with pytest.raises(ValueError, match="clearance"):
    scene.SceneConfig(clearance=-0.01)
  with pytest.raises(ValueError, match="clearance"):
    scene.SceneConfig(clearance=0.2)
