"""``rl-mjx``: the exported policy in batched MJX gives the same kind of records as on the C robot."""
import numpy as np
import pytest

from mjxdoor import benchmark
from mjxdoor.benchmark import config as bconfig
from tests.test_benchmark import CELL_KEYS, write_policy

# Both tests run this cell with a policy that holds still: its rl-mjx program is compiled
# once for the module (the tests run on one worker).
pytestmark = pytest.mark.xdist_group("test_benchmark_mjx")
CELL = {"widths": [1.0], "yaws": [0.0], "episodes": 2, "steps": 2, "openings": ["pull_ccw"],
        "door_dynamics": "fixed"}  # (a real door's closer would load the arm per episode)


def test_mjx_and_c_records_agree_for_a_policy_that_holds_still(tmp_path):
  # Zero weights: action tanh(0) = 0, so both robots hold the grasp; efforts must agree.
  policy = write_policy(tmp_path / "zero.npz", scale=0.0)
  cfg = bconfig.from_dict(CELL | {"controllers": ["rl-mjx", "rl-c"], "policy": str(policy)})
  result = benchmark.run(cfg, tmp_path / "out", progress=False)
  mjx, c = result["cells"]
  assert (mjx["controller"], c["controller"]) == ("rl-mjx", "rl-c")
  assert set(mjx) == CELL_KEYS
  assert set(mjx["per_episode"][0]) == set(c["per_episode"][0])  # one episode schema
  for cell in (mjx, c):
    assert cell["success_rate"] == 0.0 and cell["mean_time_s"] is None
    assert [e["steps"] for e in cell["per_episode"]] == [2, 2]
  # MJX gives the wrist's peaks (over every substep), the C robot its per-period readings too.
  assert mjx["mean_force"] is None and c["mean_force"] is not None
  # Holding still, both feel almost nothing (measured: 0.51 / 0.17 N, 0.080 / 0.080 N·m).
  assert 0.0 < mjx["peak_force"] < 2.0 and 0.0 < c["peak_force"] < 2.0
  np.testing.assert_allclose(mjx["peak_torque"], c["peak_torque"], atol=0.02)
  # Same definitions on both simulators (measured: agreement to ~1e-5 relative).
  np.testing.assert_allclose(mjx["mean_joint_effort"], c["mean_joint_effort"], rtol=1e-3)
  for m in ("mean_joint_acc", "mean_joint7_acc"):
    np.testing.assert_allclose(mjx[m], c[m], rtol=0.02, atol=1e-4)
  assert "## rl-mjx, pull_ccw" in (tmp_path / "out" / "grid.md").read_text()


def test_hand_over_starts_put_the_arm_in_the_recorded_postures(tmp_path):
  """``start_postures``: the arm starts where APF's ST3 left it, so a policy that holds still
  holds a different posture (other gravity torques) than from the grasp posture."""
  policy = write_policy(tmp_path / "zero.npz", scale=0.0)
  base = CELL | {"controllers": ["rl-mjx"], "policy": str(policy)}
  effort = {}
  for name, extra in (("grasp", {}), ("handover", {"start_postures": "artifacts/handover_postures.npz"})):
    cell, = benchmark.run(bconfig.from_dict(base | extra), tmp_path / name, progress=False)["cells"]
    effort[name] = [e["mean_joint_effort"] for e in cell["per_episode"]]
  # Two episodes of one cell: two recorded postures (of two start poses: close, not equal),
  # against one grasp posture twice.
  grasp, handed = np.asarray(effort["grasp"]), np.asarray(effort["handover"])
  assert abs(grasp[0] - grasp[1]) < 1e-4 * grasp[0] and abs(handed[0] - handed[1]) > 1e-3
  # (Postures recorded on a door of this width: the arm near the grasp posture, 1.8 % off.)
  assert abs(handed.mean() - grasp.mean()) > 0.01 * grasp.mean()
  with pytest.raises(ValueError, match="rl-mjx controller only"):
    bconfig.from_dict(base | {"controllers": ["rl-c"], "start_postures": "x.npz"})
  with pytest.raises(ValueError, match="no such hand-over postures file"):
    bconfig.from_dict(base | {"start_postures": str(tmp_path / "missing.npz")})
