"""``mjxdoor run``: train → export → benchmark of one experiment file in one run directory."""
import json
import tomllib

import pytest

from mjxdoor import experiment, pipeline
from mjxdoor.benchmark import config as bconfig

TINY_TRAIN = ["train.total_env_steps=200", "train.num_envs=4", "train.iterations_per_chunk=25",
              "train.min_replay=64", "train.checkpoint_every=0", "sac.batch_size=32"]
BENCHMARK_TABLE = ('\n[benchmark]\ncontrollers = ["rl-c"]\nwidths = [0.95]\nyaws = [-0.1]\n'
                   'episodes = 2\n')


@pytest.fixture
def experiment_file(tmp_path):
  path = tmp_path / "tiny.toml"
  path.write_text((experiment.EXPERIMENTS_DIR / "smoke_cpu.toml").read_text() + BENCHMARK_TABLE)
  return path


def test_both_configs_are_checked_before_anything_compiles(experiment_file):
  cfg, bench = pipeline.load(str(experiment_file), ["benchmark.steps=5", "train.num_envs=4"])
  assert cfg.name == "smoke_cpu" and cfg.train.num_envs == 4
  assert bench.widths == (0.95,) and bench.controllers == ("rl-c",) and bench.steps == 5
  # Training reads the same file and leaves [benchmark] to the benchmark.
  assert experiment.load(str(experiment_file)).train.num_envs == 8
  # Without a [benchmark] table: the experiment's own evaluation grid, in MJX and on C.
  _, default = pipeline.load("smoke_cpu")
  assert default.widths == cfg.train.eval_widths and default.controllers == ("rl-mjx", "rl-c")
  assert default.episodes == cfg.train.eval_episodes and default.openings == ("push_ccw",)
  for sets, match in ((["benchmark.widths=[3.0]"], "up to 2.0"),
                      (["benchmark.colour=1"], "unknown key"),
                      (["benchmark.policy='x.npz'"], "benchmarks the policy it trains"),
                      (["train.num_envs=0"], "num_envs")):
    with pytest.raises(ValueError, match=match):
      pipeline.load(str(experiment_file), sets)


def test_run_gathers_every_artifact_in_one_directory(tmp_path, experiment_file, capsys):
  from mjxdoor import cli
  from mjxdoor.onboard import Policy
  run = tmp_path / "run"
  sets = [a for s in [*TINY_TRAIN, "benchmark.steps=5"] for a in ("--set", s)]
  assert cli.main(["run", str(experiment_file), "--out", str(run), "--quiet", *sets]) == 0
  for name in ("config.toml", "benchmark.toml", "metrics.csv", "eval.csv", "eval_grid.json",
               "curves.png", "policy.npz", "grid.json", "grid.md", "grid.png", "run.json"):
    assert (run / name).is_file(), name
  assert any((run / "checkpoints").iterdir())
  # The training config holds the --set values; the benchmark config round-trips.
  assert experiment.load(str(run / "config.toml")).train.num_envs == 4
  bench = bconfig.from_dict(tomllib.loads((run / "benchmark.toml").read_text())["benchmark"])
  assert bench.widths == (0.95,) and bench.steps == 5 and bench.policy is None
  policy = Policy.load(run / "policy.npz")
  assert policy.metadata["provenance"]["run_dir"] == str(run)
  grid = json.loads((run / "grid.json").read_text())
  assert grid["meta"]["policy"]["checksum"] == policy.metadata["checksum"]  # the trained one
  (cell,) = grid["cells"]
  assert (cell["controller"], cell["width"], cell["yaw"], cell["episodes"]) == ("rl-c", 0.95, -0.1, 2)
  assert all(e["steps"] <= 5 for e in cell["per_episode"])
  record = json.loads((run / "run.json").read_text())
  assert record["train"]["finished"] and record["train"]["env_steps"] >= 200
  assert set(record["stages"]) == {"train_s", "benchmark_s"}
  assert record["command"].startswith(f"mjxdoor run {experiment_file}") and \
      "--set benchmark.steps=5" in record["command"]
  assert record["grid_success"] == {"rl-c/push_ccw": cell["success_rate"]}
  assert "| initial yaw | 0.95 m |" in capsys.readouterr().out
  # A second run into the same directory is refused before anything is overwritten.
  assert cli.main(["run", str(experiment_file), "--out", str(run), "--quiet", *sets]) == 2
  assert "already holds a run" in capsys.readouterr().err
