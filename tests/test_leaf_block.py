"""The block of a pull door (``leaf_block``): where the base stands, and what the simulated
robot calls a leaf resting on it."""
import mujoco
import numpy as np
import pytest

from mjxdoor import door_model, robot_spec as rs, scene
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard.apf import leaf_block as lb
from mjxdoor.sim.robot import SimRobot

PULLS = {"pull_ccw": -1, "pull_cw": 1}  # ψy of each pull type (ψx = −1)


def _frame(psi_y: int, width: float):
  """Hinge, u0, a0 and rotation of a pull door, as ``PullThenPush`` sets them up."""
  return np.array([0.0, psi_y * width / 2]), np.array([0.0, -float(psi_y)]), np.array([1.0, 0.0]), -psi_y


def _rect(centre, axis, half_long: float, half_wide: float) -> np.ndarray:
  across = np.array([-axis[1], axis[0]])
  return np.array([centre + sl * half_long * axis + sw * half_wide * across
                   for sl, sw in ((1, 1), (1, -1), (-1, -1), (-1, 1))])


def _overlap(p: np.ndarray, q: np.ndarray) -> bool:
  """Whether two convex polygons (corners in order) overlap: no separating axis."""
  for poly in (p, q):
    for i in range(len(poly)):
      edge = poly[(i + 1) % len(poly)] - poly[i]
      n = np.array([-edge[1], edge[0]])
      a, b = p @ n, q @ n
      if a.max() <= b.min() or b.max() <= a.min():
        return False
  return True


def _leaf(hinge, width, angle, rotation, u0, a0) -> np.ndarray:
  u, a = lb.leaf_axes(angle, rotation, u0, a0)
  mid = hinge + width / 2 * u + rs.DOOR_THICKNESS / 2 * a
  return _rect(mid, u, width / 2, rs.DOOR_THICKNESS / 2)


def _base(pose) -> np.ndarray:
  heading = np.array([np.cos(pose[2]), np.sin(pose[2])])
  centre = pose[:2] + (rs.BASE_LENGTH_FRONT - rs.BASE_LENGTH_REAR) / 2 * heading
  return _rect(centre, heading, (rs.BASE_LENGTH_FRONT + rs.BASE_LENGTH_REAR) / 2,
               rs.ROBOT_WIDTH / 2)


@pytest.mark.parametrize("width", [0.75, 0.9, 1.1, 1.3, 1.5])
@pytest.mark.parametrize("opening", sorted(PULLS))
def test_the_blocking_base_stands_clear_of_the_swung_leaf_and_in_the_closing_leafs_way(opening,
                                                                                      width):
  swing = lb.HOOKED
  hinge, u0, a0, rotation = _frame(PULLS[opening], width)
  pose = _block_pose(PULLS[opening], width)
  base = _base(pose)
  assert base[:, 0].max() < -0.05  # on the robot's side of the wall, clear of it
  assert not _overlap(base, _leaf(hinge, width, swing.angle, rotation, u0, a0))
  assert not _overlap(base, _leaf(hinge, width, swing.rest_angle, rotation, u0, a0))
  closing = _leaf(hinge, width, swing.rest_angle - np.radians(3.0), rotation, u0, a0)
  assert _overlap(base, closing)  # the leaf comes to rest on the base within 3°
  # turned toward the hinge side, its front corner on the leaf's side
  assert np.sign(pose[2]) == -rotation and abs(pose[2]) == pytest.approx(swing.yaw)


@pytest.mark.parametrize("width", [0.75, 1.1, 1.5])
@pytest.mark.parametrize("opening", sorted(PULLS))
def test_for_a_bar_the_base_stops_against_the_held_leaf(opening, width):
  """Turned 70° instead of 80°, the base's front face meets the leaf the rigid grasp holds at
  68°, and the base stops against it: the leaf has no way home past it, and swung 4° farther
  it would clear the base."""
  swing = lb.RIGID
  hinge, u0, a0, rotation = _frame(PULLS[opening], width)
  pose = _block_pose(PULLS[opening], width, swing)
  base = _base(pose)
  assert base[:, 0].max() < -0.05

  def meets(angle):
    return _overlap(base, _leaf(hinge, width, angle, rotation, u0, a0))

  assert all(meets(swing.angle - np.radians(d)) for d in range(0, 9))
  assert not meets(swing.angle + np.radians(4.0))
  assert np.sign(pose[2]) == -rotation and abs(pose[2]) == pytest.approx(swing.yaw)


def _block_pose(psi_y: int, width: float, swing=lb.HOOKED) -> np.ndarray:
  hinge, u0, a0, rotation = _frame(psi_y, width)
  return lb.block_pose(hinge, width, rotation, u0, a0, swing)


def test_the_two_pull_types_block_as_mirror_images():
  ccw, cw = _block_pose(-1, 1.1), _block_pose(1, 1.1)
  np.testing.assert_allclose(cw, ccw * np.array([1.0, -1.0, -1.0]), atol=1e-12)


def test_the_base_blocks_only_a_doorway_it_can_back_through():
  assert lb.can_block(0.75) and lb.can_block(1.5)
  assert not lb.can_block(0.72)  # 0.68 m clear at 90°: 1 cm a side


def test_a_bars_rigid_grasp_swings_the_leaf_less_far_and_turns_the_base_gently():
  assert lb.swing_for("bar") is lb.swing_for(HandleType.BAR) is lb.RIGID
  assert lb.swing_for("lever") is lb.swing_for("knob") is lb.swing_for(None) is lb.HOOKED
  assert lb.RIGID.angle < np.radians(70.0) < lb.HOOKED.angle  # a bar stalls near 70°
  assert lb.RIGID.holding_turn and not lb.HOOKED.holding_turn
  with pytest.raises(ValueError, match="unknown handle type"):
    lb.swing_for("hook")


def test_the_base_tracks_its_goal_no_faster_than_the_turn_it_is_allowed():
  from mjxdoor.onboard.apf.config import APFConfig
  cfg = APFConfig()
  goal = np.array([0.0, 0.0, 1.2])  # a quarter turn and more away
  _, fast = lb.track_pose(np.zeros(3), goal, cfg)
  _, gentle = lb.track_pose(np.zeros(3), goal, cfg, cfg.base.hold_max_omega)
  assert fast == pytest.approx(cfg.base.base_max_omega)
  assert gentle == pytest.approx(cfg.base.hold_max_omega)


def _blocked_robot(closer_moment: float) -> SimRobot:
  """A 1.1 m Pull-CCW door at the lever's swing angle with the base at its block pose, let go."""
  door = door_model.DoorDynamics(closer_moment=closer_moment, closer_damping=14.0)
  cfg = scene.SceneConfig(width=1.1, opening=OpeningType.PULL_CCW, handle=HandleType.LEVER,
                          base_pose=tuple(_block_pose(-1, 1.1)),
                          latched=False, door=door)
  robot = SimRobot(cfg)
  robot.d.qpos[robot.hinge_q] = lb.HOOKED.angle
  mujoco.mj_forward(robot.m, robot.d)
  for _ in range(20):  # 4 s, the commands zero
    robot.step()
  return robot


def test_a_closer_leaf_resting_on_the_blocking_base_is_no_collision_and_a_crushing_one_is():
  resting = _blocked_robot(closer_moment=13.8)
  assert np.degrees(resting.door_angle()) > 78.0  # held open by the base's corner
  assert 0.5 < resting.leaf_on_base_peak < rs.LEAF_ON_BASE_MAX_FORCE
  assert not resting.collided
  crushing = _blocked_robot(closer_moment=300.0)
  assert crushing.leaf_on_base_peak > rs.LEAF_ON_BASE_MAX_FORCE and crushing.collided
