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


def test_one_controller_alone_is_planned_aggregated_and_written_without_ratios():
  """``--controllers rl``: only the RL half of the same doors (a policy's change measured
  without rerunning APF); its table has RL's numbers and no APF/RL ratio."""
  both = compare.plan(["pull_cw"], ["knob"], [0.75, 0.9], 2)
  rl = compare.plan(["pull_cw"], ["knob"], [0.75, 0.9], 2, controllers=["rl"])
  assert rl == [r for r in both if r.controller == "rl"] and len(rl) == 4
  rows = [{"controller": r.controller, "door": r.door, "handle": r.handle, "width": r.width,
           "seed": r.seed, "start_yaw": 0.0, "success": r.seed == 0, "st4_success": True,
           "state": "DONE", "door_force_at_handle_n": 5.0,
           "st4": {m: 2.0 for m in compare.ST4_METRICS} | {"apf_took_over_at": None}}
          for r in rl]
  agg = compare.aggregates(rows)
  assert "apf" not in agg and agg["rl"]["success_rate"] == 0.5 and compare.ratios(agg) == {}
  md = compare.markdown({"meta": {"door": "pull_cw", "handle": "knob", "door_dynamics": "real"},
                         "aggregates": agg, "ratios": {}, "runs": rows})
  assert "| success_rate | – | 0.5 | – |" in md
  with pytest.raises(ValueError, match="controllers must be some of"):
    compare.plan(["pull_cw"], ["knob"], [0.9], 1, controllers=["mpc"])


def test_several_door_types_and_handles_are_planned_and_judged_per_type():
  """``--door all --handle all``: every type × handle × start for both controllers, each
  type's RL runs with its own default policy; aggregates and APF/RL ratios per type too."""
  runs = compare.plan(["push_ccw", "pull_cw"], ["lever", "bar"], [0.9], 2)
  assert len(runs) == 2 * 2 * 2 * 2
  assert {(r.door, r.handle) for r in runs} == {("push_ccw", "lever"), ("push_ccw", "bar"),
                                                ("pull_cw", "lever"), ("pull_cw", "bar")}
  rl = {r.door: r.policy for r in runs if r.controller == "rl"}
  assert rl == {"push_ccw": str(compare.default_policy("push_ccw")),
                "pull_cw": str(compare.default_policy("pull_cw"))}
  assert all(r.policy is None for r in runs if r.controller == "apf")

  def row(run, force, acc, success=True):
    st4 = {m: 1.0 for m in compare.ST4_METRICS} | {"st4_peak_force_n": force,
                                                     "st4_mean_joint_acc": acc}
    return {"controller": run.controller, "door": run.door, "handle": run.handle,
            "width": run.width, "seed": run.seed, "yaw": None, "start_yaw": 0.0,
            "success": success, "st4_success": success, "st4": st4, "state": "DONE",
            "door_force_at_handle_n": 10.0}
  # APF pushes twice the RL's peak on push doors, the same on pulls; RL fails one pull.
  rows = [row(r, 20.0 if r.controller == "apf" and r.door == "push_ccw" else 10.0, 1.0,
              success=not (r.controller == "rl" and r.door == "pull_cw" and r.seed == 0
                           and r.handle == "bar"))
          for r in runs]
  # APF took one RL pull over, at 0.3 rad; none of the others.
  for r in rows:
    took = r["controller"] == "rl" and r["door"] == "pull_cw" and r["seed"] == 1 and r["handle"] == "bar"
    r["st4"] |= {"apf_took_over": float(took), "apf_took_over_at": 0.3 if took else None}
  agg = compare.aggregates(rows)
  assert agg["rl"]["success_rate"] == pytest.approx(7 / 8)
  assert agg["by_door"]["pull_cw"]["rl"]["success_rate"] == pytest.approx(3 / 4)
  assert agg["by_door"]["push_ccw"]["rl"]["success_rate"] == 1.0
  rat = compare.ratios(agg)
  assert rat["by_door"]["push_ccw"]["st4_peak_force_n"] == pytest.approx(2.0)
  assert rat["by_door"]["pull_cw"]["st4_peak_force_n"] == pytest.approx(1.0)
  assert rat["st4_peak_force_n"] == pytest.approx(15.0 / 10.0)
  assert agg["by_door"]["pull_cw"]["rl"]["apf_took_over"] == pytest.approx(1 / 4)
  assert "apf_took_over" not in rat and "apf_took_over" not in rat["by_door"]["pull_cw"]
  md = compare.markdown({"meta": {"door": ["push_ccw", "pull_cw"], "handle": ["lever", "bar"],
                                  "door_dynamics": "real"},
                         "aggregates": agg, "ratios": rat, "runs": rows})
  assert "push_ccw, pull_cw" in md and "| opening type |" in md
  assert "| pull_cw | 4 | 1 | 0.75 | 1 | 1 | 1 | 0.25 |" in md
  assert md.count("(APF took ST4 over at 17°)") == 1
