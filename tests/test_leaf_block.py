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
  hinge, u0, a0, rotation = _frame(PULLS[opening], width)
  pose = _block_pose(PULLS[opening], width)
  base = _base(pose)
  assert base[:, 0].max() < -0.05  # on the robot's side of the wall, clear of it
  assert not _overlap(base, _leaf(hinge, width, lb.BLOCK_ANGLE, rotation, u0, a0))
  assert not _overlap(base, _leaf(hinge, width, lb.REST_ANGLE, rotation, u0, a0))
  closing = _leaf(hinge, width, lb.REST_ANGLE - np.radians(3.0), rotation, u0, a0)
  assert _overlap(base, closing)  # the leaf comes to rest on the base within 3°
  # turned toward the hinge side, its front corner on the leaf's side
  assert np.sign(pose[2]) == -rotation and abs(pose[2]) == pytest.approx(lb.BLOCK_YAW)


def _block_pose(psi_y: int, width: float) -> np.ndarray:
  hinge, u0, a0, rotation = _frame(psi_y, width)
  return lb.block_pose(hinge, width, rotation, u0, a0)


def test_the_two_pull_types_block_as_mirror_images():
  ccw, cw = _block_pose(-1, 1.1), _block_pose(1, 1.1)
  np.testing.assert_allclose(cw, ccw * np.array([1.0, -1.0, -1.0]), atol=1e-12)


def test_the_base_blocks_only_a_doorway_it_can_back_through_and_not_holding_a_bar():
  assert lb.can_block("lever", 0.75) and lb.can_block("knob", 1.5) and lb.can_block(None, 1.1)
  assert not lb.can_block("lever", 0.72)  # 0.68 m clear at 90°: 1 cm a side
  assert not lb.can_block("bar", 1.1)
  with pytest.raises(ValueError, match="unknown handle type"):
    lb.can_block("hook", 1.1)


def _blocked_robot(closer_moment: float) -> SimRobot:
  """A 1.1 m Pull-CCW door at ``BLOCK_ANGLE`` with the base at its block pose, let go."""
  door = door_model.DoorDynamics(closer_moment=closer_moment, closer_damping=14.0)
  cfg = scene.SceneConfig(width=1.1, opening=OpeningType.PULL_CCW, handle=HandleType.LEVER,
                          base_pose=tuple(_block_pose(-1, 1.1)),
                          latched=False, door=door)
  robot = SimRobot(cfg)
  robot.d.qpos[robot.hinge_q] = lb.BLOCK_ANGLE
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
