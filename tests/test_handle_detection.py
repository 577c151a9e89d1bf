"""ST1 handle pose from depth and mask (numpy), on rendered scenes of the simulated robot."""
import numpy as np
import pytest

from mjxdoor import scene
from mjxdoor.onboard import handle_detection as hd
from mjxdoor.sim.robot import SimRobot
from mjxdoor.sim.st1_benchmark import CAMERA_AHEAD

POSITION_TOL = 0.02  # m, the target (the paper reports 0.027 m)
AXIS_TOL = 5.0  # degrees


def _view(handle, dist, dy=0.0, yaw=0.0):
  robot = SimRobot(scene.SceneConfig(width=1.0, handle=handle,
                                     base_pose=(-dist - CAMERA_AHEAD, dy - 0.2, yaw)))
  return robot, robot.handle_view()


@pytest.mark.parametrize("handle", ["lever", "knob", "bar"])
@pytest.mark.parametrize("dist", [1.0, 1.75])
def test_pose_from_noisy_depth(handle, dist):
  robot, (_, depth, mask, k, base_from_cam) = _view(handle, dist, -0.15, 0.1)
  clean = hd.estimate(depth, mask, k, base_from_cam, rng=np.random.default_rng(1))
  noisy = hd.estimate(hd.depth_noise(depth, np.random.default_rng(2)), mask, k, base_from_cam,
                      rng=np.random.default_rng(1))
  assert np.linalg.norm(noisy.position - clean.position) < POSITION_TOL
  m, d = robot.m, robot.d
  rb = d.xmat[m.body("base").id].reshape(3, 3)
  door_normal = rb.T @ np.array([-1.0, 0.0, 0.0])
  assert np.degrees(np.arccos(noisy.normal @ door_normal)) < AXIS_TOL
  assert np.degrees(np.arccos(noisy.vertical[2])) < AXIS_TOL
  # The estimate lies on the handle: within a lever's length of its grasp point.
  grasp = rb.T @ (d.site_xpos[m.site("grasp_target").id] - d.xpos[m.body("base").id])
  assert np.linalg.norm(clean.position - grasp) < 0.1


def test_backprojection_recovers_a_known_point():
  k = hd.Intrinsics.from_fovy(58.0, 64, 48)
  depth = np.full((48, 64), 2.0)
  mask = np.zeros((48, 64), bool)
  mask[10, 50] = True
  p = hd.backproject(depth, mask, k)[0]
  assert p[2] == pytest.approx(-2.0)
  # The pixel's ray: its angle from the axis matches the pixel's offset through the focal length.
  assert p[0] / 2.0 == pytest.approx((50.5 - 32) / k.fx) and p[1] / 2.0 == pytest.approx(-(10.5 - 24) / k.fy)


def test_no_handle_is_reported_never_a_wrong_pose():
  _, (_, depth, mask, k, base_from_cam) = _view("lever", 1.0)
  with pytest.raises(hd.NoHandle):
    hd.estimate(depth, np.zeros_like(mask), k, base_from_cam)  # empty mask (a black image)
  with pytest.raises(hd.NoHandle):
    hd.estimate(np.full_like(depth, np.nan), mask, k, base_from_cam)  # NaN depth everywhere
  with pytest.raises(ValueError):
    hd.estimate(depth[:10], mask, k, base_from_cam)


def test_ransac_finds_the_plane_among_outliers():
  rng = np.random.default_rng(0)
  plane = np.c_[rng.uniform(-1, 1, (300, 2)), np.zeros(300)] + rng.normal(0, 0.001, (300, 3))
  outliers = rng.uniform(-1, 1, (100, 3))
  normal, _, inliers = hd.fit_plane_ransac(np.vstack([plane, outliers]), rng=rng)
  assert abs(abs(normal[2]) - 1) < 1e-3 and inliers[:300].mean() > 0.95 and inliers[300:].mean() < 0.1


def test_dilation_grows_a_border_mask_inward_only():
  from mjxdoor.onboard.handle_detection import dilate
  mask = np.zeros((10, 12), bool)
  mask[0, 5] = True  # on the top border
  grown = dilate(mask, 2)
  assert grown[:3, 3:8].all() and grown.sum() == 3 * 5  # a 5×5 square cut by the border
  assert not grown[-3:].any()  # nothing wrapped round to the bottom rows
