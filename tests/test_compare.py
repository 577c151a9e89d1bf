"""``mjxdoor compare``: APF and the RL policy on the same door in the whole task, the ST4
window of each measured, the records written as the issue's schema asks."""
import json

import numpy as np
import pytest

from mjxdoor import cli
from mjxdoor.sim import compare


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
  out = tmp_path_factory.mktemp("compare")
  code = cli.main(["compare", "--width", "0.9", "--seeds", "1", "--door-dynamics", "real",
                   "--workers", "1", "--out", str(out), "--quiet"])
  return code, out


def test_compare_runs_both_controllers_on_one_door_and_writes_json_md_png(compared):
  code, out = compared
  assert code == 0
  result = json.loads((out / "compare.json").read_text())
  runs = result["runs"]
  assert [r["controller"] for r in runs] == ["apf", "rl"]
  # The same door and start for both: its dynamics and the force it needs at the handle.
  assert runs[0]["door_model"] == runs[1]["door_model"]
  assert runs[0]["start_yaw"] == runs[1]["start_yaw"]
  assert runs[0]["door_force_at_handle_n"] > 0
  for c in ("apf", "rl"):
    agg = result["aggregates"][c]
    for key in ("success_rate", "st4_peak_force_n", "st4_mean_force_n", "st4_mean_joint_acc",
                "guard_interventions"):
      assert key in agg
  apf = runs[0]["st4"]
  # APF's ST4 on this door: seconds long, gentle, its peak above its mean.
  assert apf["st4_time_s"] > 3 and 0 < apf["st4_mean_force_n"] <= apf["st4_peak_force_n"] < 90
  assert len(apf["st4_series"]["t"]) == len(apf["st4_series"]["force"]) > 10
  md = (out / "compare.md").read_text()
  assert "paper APF/RL" in md and "st4_peak_force_n" in md
  assert (out / "compare.png").stat().st_size > 5000


def test_the_st4_window_is_cut_from_the_records(tmp_path):
  """Only the periods inside ST4 count, and the acceleration starts from the period before."""
  from mjxdoor.onboard.apf.task import Record
  trace = compare._Trace()  # pylint: disable=protected-access
  for i in range(1, 11):
    qd = np.full(7, 0.1 * i if 4 <= i <= 7 else 0.0)
    trace.rows.append((0.2 * i, float(i), 0.5, 1.0, qd, 0.1 * i, 0.3))
  window = compare.st4_window(trace, [Record("ST3", 0.0, 0.6), Record("ST4", 0.6, 1.4, "done")])
  assert window["st4_peak_force_n"] == 7.0 and window["st4_mean_force_n"] == pytest.approx(5.5)
  assert window["st4_mean_joint_acc"] == pytest.approx(np.mean([2.0, 0.5, 0.5, 0.5]))
  # Without the start from rest (2.0) and the last period: the arm moving.
  assert window["st4_moving_joint_acc"] == pytest.approx(0.5)
  assert compare.st4_window(trace, [Record("ST3", 0.0, 0.8)]) is None


def test_compare_refuses_a_bad_policy_file_before_any_run(tmp_path, capsys):
  bad = tmp_path / "bad.npz"
  bad.write_bytes(b"not a zip")
  assert cli.main(["compare", "--policy", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
  assert "not an .npz policy file" in capsys.readouterr().err
  assert not (tmp_path / "o").exists()
