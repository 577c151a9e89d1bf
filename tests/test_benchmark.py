"""``mjxdoor benchmark``: config validation, records, the paper-layout tables, files, CLI."""
import dataclasses
import importlib.util
import json
import sys

import numpy as np
import pytest

from mjxdoor import benchmark, paper_results
from mjxdoor.benchmark import config as bconfig
from mjxdoor.benchmark import controllers, report
from mjxdoor.benchmark.runner import INTERACTION_METRICS, cell_record

HAS_APF = importlib.util.find_spec("mjxdoor.sim.apf_run") is not None
needs_apf = pytest.mark.skipif(not HAS_APF, reason="mjxdoor.sim.apf_run not installed yet")
CELL_KEYS = {"controller", "opening", "handle", "width", "yaw", "episodes", "success_rate",
             "collision_rate", "mean_time_s", "std_time_s", *INTERACTION_METRICS, "per_episode"}


def write_policy(path, scale: float = 1.0, seed: int = 0):
  """An exported policy file (the real format) with random (or, scale 0, zero) weights."""
  from mjxdoor import experiment, export
  from mjxdoor.onboard import PolicyContract, bench
  p = bench.random_policy(seed=seed)
  arrays = {}
  names = [f"hidden_{i}" for i in range(len(p.hidden))] + ["mean"]
  for name, (w, b) in zip(names, [*p.hidden, p.head]):
    arrays[f"{name}_kernel"] = (w * scale).astype(np.float32)
    arrays[f"{name}_bias"] = (b * scale).astype(np.float32)
  arrays["obs_mean"] = p.obs_mean.astype(np.float32)
  arrays["obs_std"] = p.obs_std.astype(np.float32)
  cfg = experiment.load("smoke_cpu")
  return export.write_policy(path, arrays, names, PolicyContract(), {"source": "test"}, cfg.env)


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
  return write_policy(tmp_path_factory.mktemp("policy") / "policy.npz")


def test_paper_numbers_are_the_papers_grid_and_consistent():
  from agents.evaluate import PAPER_WIDTHS, PAPER_YAWS
  assert paper_results.WIDTHS == PAPER_WIDTHS and paper_results.YAWS == PAPER_YAWS
  assert set(paper_results.GRID) == {(w, y) for w in PAPER_WIDTHS for y in PAPER_YAWS}
  # The printed average row is the mean of its column: a check on the transcription.
  for w, (sr, t) in paper_results.GRID_AVERAGE.items():
    col = [paper_results.GRID[(w, y)] for y in PAPER_YAWS]
    assert abs(np.mean([c[0] for c in col]) - sr) < 0.006
    assert abs(np.mean([c[1] for c in col]) - t) < 0.006
  assert paper_results.grid_cell(0.75, 0.3) == (0.50, 14.62)
  assert abs(paper_results.real_world_ratio("mean_joint_acc") - 1.82) < 0.01  # "1.82× smoother"
  assert paper_results.real_world_ratio("peak_force") == 3.27


def test_interaction_metrics_are_named_as_the_robot_measures_them():
  from mjxdoor.sim.run_policy import EpisodeResult
  fields = {f.name for f in dataclasses.fields(EpisodeResult)}
  assert set(INTERACTION_METRICS) <= fields
  assert {m for m, _, _ in report.COMPARISON_ROWS} - {"success_rate", "time_to_open_s"} <= fields


def test_defaults_are_the_papers_grid():
  cfg = benchmark.BenchmarkConfig()
  assert cfg.widths == (0.75, 0.9, 1.0, 1.25) and cfg.yaws == (-0.3, 0.0, 0.3)
  assert cfg.controllers == ("rl-c", "apf") and cfg.openings == ("push_ccw",)


@pytest.mark.parametrize("flags, match", [
    ({"widths": [0.6]}, "0.7 m"),
    ({"widths": [1.0, 2.5]}, "up to 2.0"),
    ({"yaws": [4.0]}, "yaw"),
    ({"controllers": ["rl-x"]}, "unknown controller.*rl-x"),
    ({"controllers": []}, "no controller"),
    ({"episodes": 0}, "episodes"),
    ({"openings": ["sideways"]}, "unknown opening type 'sideways'"),
    ({"handle": "rope"}, "unknown handle type 'rope'"),
    ({"widths": [1.0, 1.0]}, "repeat"),
    ({"episodes": "many"}, "benchmark.episodes must be an integer"),
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
    ({"hold_time": -0.2}, r"^hold_time -0.2 s must be >= 0"),
    ({"hold_time": 0.3}, "whole number of control periods"),
])
def test_bad_inputs_are_rejected_naming_the_problem(flags, match):
  with pytest.raises(ValueError, match=match):
    bconfig.from_dict(flags)


def test_config_sources_toml_then_sets_then_flags(tmp_path):
  f = tmp_path / "grid.toml"
  f.write_text('[benchmark]\nwidths = [0.8, 1.1]\nepisodes = 3\nopening = "pull_cw"\n')
  cfg = bconfig.load(f, ["benchmark.episodes=5"], yaws=[0.1])
  assert cfg.widths == (0.8, 1.1) and cfg.episodes == 5 and cfg.yaws == (0.1,)
  assert cfg.openings == ("pull_cw",)
  with pytest.raises(ValueError, match="benchmark takes only"):
    bconfig.load(f, ["train.num_envs=4"])
  with pytest.raises(ValueError, match=r"no \[benchmark\] table"):
    bconfig.load("smoke_cpu")  # an experiment without one: say so, don't run the defaults
  assert bconfig.from_dict(
      __import__("tomllib").loads(bconfig.dumps(cfg))["benchmark"]) == cfg  # round trip


def test_policy_problems_are_reported(tmp_path, monkeypatch, policy_file):
  monkeypatch.setattr(bconfig, "DEFAULT_POLICY", tmp_path / "artifacts" / "door_push_ccw.npz")
  with pytest.raises(ValueError, match="no policy.*mjxdoor train.*mjxdoor export"):
    controllers.resolve_policy(None)
  bconfig.DEFAULT_POLICY.parent.mkdir()
  bconfig.DEFAULT_POLICY.write_bytes(policy_file.read_bytes())
  assert controllers.resolve_policy(None) == bconfig.DEFAULT_POLICY  # dropping it in is enough
  with pytest.raises(ValueError, match="no such file"):
    controllers.resolve_policy(tmp_path / "nothere.npz")
  with pytest.raises(ValueError, match="neither policy.npz nor checkpoints"):
    controllers.resolve_policy(tmp_path)
  bad = tmp_path / "bad.npz"
  bad.write_bytes(b"not a zip file")
  with pytest.raises(ValueError, match="not an .npz policy file"):
    benchmark.run(bconfig.from_dict({"controllers": ["rl-c"], "policy": str(bad)}), progress=False)


def test_missing_apf_is_a_clear_error(monkeypatch):
  monkeypatch.setitem(sys.modules, controllers.APF_MODULE, None)
  with pytest.raises(ValueError, match="'apf' is not available.*apf_run"):
    benchmark.run(bconfig.from_dict({"controllers": ["apf"], "widths": [1.0], "yaws": [0.0]}),
                  progress=False)


def _episode(success, time, force, seed):
  ep = {m: force for m in INTERACTION_METRICS}
  ep |= {"success": success, "time_to_open_s": time if success else None, "collided": False,
         "final_angle": 1.0, "steps": 10, "seed": seed, "episode": seed}
  return ep


def _synthetic_result():
  """rl-c on the paper's grid with known numbers (success = width − 0.5, time = 10·width),
  and APF at twice RL's forces on two of its doors."""
  cells = []
  for w in paper_results.WIDTHS:
    for y in paper_results.YAWS:
      n_ok = int(round((w - 0.5) * 4))
      eps = [_episode(e < n_ok, 10 * w + e, 2.0, e) for e in range(4)]
      cells.append(cell_record("rl-c", "push_ccw", "lever", w, y, eps))
  for w in (0.9, 1.0):
    cells.append(cell_record("apf", "push_ccw", "lever", w, 0.0,
                             [_episode(True, 12.0, 4.0, e) for e in range(4)]))
  cfg = bconfig.from_dict({"controllers": ["rl-c", "apf"], "episodes": 4})
  return {"meta": {"date": "today", "commit": "abc", "cpu": "cpu", "config": cfg.to_dict()},
          "cells": cells}


def _row(md: str, first: str) -> list[str]:
  line = next(l for l in md.splitlines() if l.startswith(f"| {first}"))
  return [c.strip() for c in line.strip("|").split("|")]


def test_grid_md_puts_ours_and_the_papers_in_the_right_cells():
  result = _synthetic_result()
  c = next(c for c in result["cells"] if (c["width"], c["yaw"]) == (0.75, 0.3))
  assert c["success_rate"] == 0.25 and c["mean_time_s"] == 7.5 and c["std_time_s"] == 0.0
  md = report.markdown(result)
  header = _row(md, "initial yaw")
  assert header == ["initial yaw", "0.75 m", "0.9 m", "1 m", "1.25 m"]
  right = _row(md, "Right (+0.30)")  # first table: rl-c
  assert right[1] == "0.25 / 7.50 (paper 0.50 / 14.62)"
  assert right[2] == "0.50 / 9.50 (paper 0.77 / 13.36)"  # 2 of 4 open, at 9.0 and 10.0 s
  assert right[4] == "0.75 / 13.50 (paper 1.00 / 9.08)"
  left = _row(md, "Left (-0.30)")
  assert left[3] == "0.50 / 10.50 (paper 1.00 / 8.18)"
  average = _row(md, "Average")
  assert average[1] == "0.25 / 7.50 (paper 0.83 / 10.69)"
  # APF's table has no paper numbers (the paper has no APF grid).
  apf_md = md.split("## apf, push_ccw")[1].split("##")[0]
  assert "paper" not in apf_md and "1.00 / 12.00" in apf_md
  # The APF-versus-RL table over the two common doors: forces 4 vs 2 -> 2.00, paper 3.27.
  comp = md.split("## APF versus RL")[1]
  peak = _row(comp, "peak wrist force")
  assert peak[1:4] == ["4.00", "2.00", "2.00"] and peak[6] == "3.27"
  acc = _row(comp, "mean joint acceleration")
  assert acc[4:7] == ["0.042", "0.023", "1.83"]
  time = _row(comp, "time to open")
  assert time[1] == "12.00" and time[2] == "10.00"  # RL: 9, 10 s (0.9 m) and 10, 11 s (1.0 m)


def test_rl_c_end_to_end_writes_schema_json_md_png(tmp_path, policy_file):
  from mjxdoor.onboard import Policy
  from mjxdoor.sim import run_policy
  cfg = bconfig.from_dict({"controllers": ["rl-c"], "widths": [0.8, 1.2], "yaws": [0.2],
                           "episodes": 2, "steps": 4, "seed": 7, "policy": str(policy_file)})
  benchmark.run(cfg, tmp_path, progress=False, command="test")
  strict = json.loads((tmp_path / "grid.json").read_text(),
                      parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
  cells = strict["cells"]
  assert [(c["width"], c["yaw"]) for c in cells] == [(0.8, 0.2), (1.2, 0.2)]
  policy = Policy.load(policy_file)
  for c in cells:
    assert set(c) == CELL_KEYS and c["controller"] == "rl-c" and c["episodes"] == 2
    assert [e["seed"] for e in c["per_episode"]] == [7, 8]
    assert c["success_rate"] == np.mean([e["success"] for e in c["per_episode"]])
    from mjxdoor import door_model  # each seed's real door, as the benchmark drew it
    direct = [run_policy.run_episode(policy, c["width"], 0.2, steps=4, seed=s,
                                     door=door_model.of("real", c["width"], s)) for s in (7, 8)]
    assert c["peak_force"] == pytest.approx(np.mean([r.peak_force for r in direct]))
    assert c["mean_joint7_acc"] == pytest.approx(np.mean([r.mean_joint7_acc for r in direct]))
  assert strict["meta"]["policy"]["checksum"] == policy.metadata["checksum"]
  assert strict["meta"]["config"]["seed"] == 7
  md = (tmp_path / "grid.md").read_text()
  assert "## rl-c, push_ccw" in md and "0.8 m" in md and "APF versus RL" not in md
  assert "trained on door_push_ccw" in md
  png = (tmp_path / "grid.png").read_bytes()
  assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000


def test_cli_reports_bad_inputs(capsys):
  from mjxdoor import cli
  assert cli.main(["benchmark", "--controllers", "rl-c", "--widths", "0.5", "--quiet"]) == 2
  assert "0.7 m" in capsys.readouterr().err
  assert cli.main(["benchmark", "--controllers", "ppo", "--quiet"]) == 2
  assert "unknown controller(s) ['ppo']" in capsys.readouterr().err
  assert cli.main(["benchmark", "--controllers", "rl-c", "--policy", "/nonexistent.npz"]) == 2
  assert "no such file" in capsys.readouterr().err


@needs_apf
def test_cli_rl_c_and_apf_with_the_comparison_and_videos(tmp_path, policy_file, capsys):
  from mjxdoor import cli
  out = tmp_path / "out"
  rc = cli.main(["benchmark", "--policy", str(policy_file), "--widths", "0.9", "--yaws", "0",
                 "--episodes", "1", "--steps", "3", "--out", str(out), "--video", str(tmp_path / "v"),
                 "--quiet"])
  assert rc == 0
  cells = json.loads((out / "grid.json").read_text())["cells"]
  assert [c["controller"] for c in cells] == ["rl-c", "apf"]
  assert all(c["mean_force"] is not None and c["mean_force"] >= 0 for c in cells)
  md = (out / "grid.md").read_text()
  assert "## APF versus RL on the MuJoCo C robot, push_ccw" in md
  ratio = float(_row(md.split("## APF versus RL")[1], "mean wrist force")[3])
  assert ratio == pytest.approx(cells[1]["mean_force"] / cells[0]["mean_force"], rel=0.01)
  assert sorted(p.name for p in (tmp_path / "v").iterdir()) == [
      "apf_push_ccw_w0.9_y+0.00.gif", "rl-c_push_ccw_w0.9_y+0.00.gif"]
  assert "| Center (+0.00) |" in capsys.readouterr().out  # the table is printed


def test_render_writes_one_episode(tmp_path, policy_file, capsys):
  from PIL import Image
  from mjxdoor import cli
  video = tmp_path / "ep.gif"
  assert cli.main(["render", "--policy", str(policy_file), "--width", "1.1", "--yaw", "-0.1",
                   "--steps", "3", "--out", str(video)]) == 0
  assert "rl-c, push_ccw, 1.1 m, yaw -0.10" in capsys.readouterr().out
  with Image.open(video) as im:
    assert 2 <= im.n_frames <= 4  # the start and one frame per step taken


def test_apf_versus_rl_falls_back_to_mjx_without_forces():
  result = _synthetic_result()
  for c in result["cells"]:
    if c["controller"] == "rl-c":
      c["controller"] = "rl-mjx"
      for e in c["per_episode"]:
        e.update(mean_force=None, peak_force=None, mean_torque=None, peak_torque=None)
  comp = report.markdown(result).split("## APF versus RL")[1]
  assert comp.startswith(" (APF on the MuJoCo C robot, RL in MJX")
  assert _row(comp, "peak wrist force")[1:4] == ["4.00", "–", "–"]
  assert _row(comp, "mean joint effort")[1:4] == ["4.00", "2.00", "2.00"]
