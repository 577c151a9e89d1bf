"""The training pipeline end to end on a fast probe task: learning, checkpoints, resume,
SIGKILL, two devices, and config errors before anything compiles."""
import csv
import os
import pathlib
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from agents.checkpoint import Checkpointer
from agents.sac import runner
from agents.sac.train import Trainer
from mjxdoor import experiment

REPO = pathlib.Path(__file__).resolve().parent.parent

REACH = {
    "experiment": {"name": "reach", "env": "probe_reach"},
    "sac": {"policy_hidden": [32, 32], "q_encoder": 32, "q_hidden": [32, 32], "batch_size": 128,
            "actor_lr": 1e-3, "critic_lr": 1e-3, "alpha_lr": 1e-3,
            "normalize_observations": True},
    "train": {"num_envs": 16, "total_env_steps": 6400, "updates_per_batch": 2,
              "replay_capacity": 8192, "min_replay": 256, "iterations_per_chunk": 40,
              "eval_every": 0, "checkpoint_every": 640, "seed": 3},
}


def _cfg(**train):
  data = {k: dict(v) for k, v in REACH.items()}
  data["train"].update(train)
  return experiment.load(data)


def _leaves_equal(a, b):
  la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
  assert len(la) == len(lb)
  for x, y in zip(la, lb):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _random_reach_reward(env, episodes=256):
  keys = jax.random.split(jax.random.PRNGKey(0), episodes)
  s = jax.vmap(env.reset)(keys)
  total = 0.0
  for t in range(env.episode_steps):
    a = jax.random.uniform(jax.random.PRNGKey(t + 1), (episodes, 1), minval=-1, maxval=1)
    s = jax.vmap(env.step)(s, a)
    total += float(s.reward.mean())
  return total / env.episode_steps


def test_learns_the_reach_task_beyond_random(tmp_path):
  result = runner.train(_cfg(), tmp_path / "run", progress=False)
  assert result["finished"]
  import envs
  random_reward = _random_reach_reward(envs.make("probe_reach"))
  learned = result["last"]["reward"]
  assert result["last"]["alpha"] > 0 and np.isfinite(result["last"]["critic_loss"])
  # Random steering keeps |x| around 0.5-0.6; a learned policy holds the point near 0.
  assert learned > random_reward + 0.25, (learned, random_reward)
  for name in ("config.toml", "metrics.csv", "curves.png"):
    assert (tmp_path / "run" / name).exists()


def test_checkpoint_round_trip(tmp_path):
  cfg = _cfg()
  trainer = Trainer(cfg.make_env(), cfg.sac, cfg.train)
  ts = trainer.init(jax.random.PRNGKey(0))
  ts, _ = trainer.run_chunk(ts)
  ckpt = Checkpointer(tmp_path / "ck", with_buffer=True)
  ckpt.save(int(ts.env_steps), ts)
  restored, step = ckpt.restore(trainer.init(jax.random.PRNGKey(1)))
  assert step == int(ts.env_steps)
  _leaves_equal(restored, ts)
  ckpt.close()


def test_corrupted_checkpoint_is_reported(tmp_path):
  cfg = _cfg()
  trainer = Trainer(cfg.make_env(), cfg.sac, cfg.train)
  ts = trainer.init(jax.random.PRNGKey(0))
  ckpt = Checkpointer(tmp_path / "ck")
  ckpt.save(7, ts)
  for f in (tmp_path / "ck" / "7").rglob("*"):
    if f.is_file() and f.stat().st_size > 100:
      f.write_bytes(b"\x00garbage" * 8)
  with pytest.raises(ValueError, match="could not be restored"):
    ckpt.restore(ts)


def test_interrupted_and_resumed_run_reproduces_the_uninterrupted_one(tmp_path):
  full = runner.train(_cfg(), tmp_path / "full", progress=False)
  part = runner.train(_cfg(), tmp_path / "part", progress=False, max_chunks=4)
  assert not part["finished"]
  resumed = runner.train(None, tmp_path / "part", resume=True, progress=False)
  assert resumed["finished"] and resumed["env_steps"] == full["env_steps"]
  _leaves_equal(resumed["state"].policy_params, full["state"].policy_params)
  _leaves_equal(resumed["state"].q_params, full["state"].q_params)
  _leaves_equal(resumed["state"].buffer.data, full["state"].buffer.data)


def test_init_from_starts_the_learner_from_another_run_and_everything_else_afresh(tmp_path):
  first = runner.train(_cfg(total_env_steps=1280), tmp_path / "first", progress=False)
  tuned = runner.train(_cfg(total_env_steps=640, init_from=str(tmp_path / "first")),
                       tmp_path / "tuned", progress=False, max_chunks=0)
  ts, before = tuned["state"], first["state"]
  for field in runner.LEARNER_FIELDS:
    _leaves_equal(getattr(ts, field), getattr(before, field))
  assert int(ts.env_steps) == 0 and int(ts.grad_steps) == 0  # a new run: its own counts
  assert float(ts.normalizer.count) == float(before.normalizer.count) > 0
  # Networks of other sizes do not fit: refused by name, before any training.
  with pytest.raises(ValueError, match="does not fit this run"):
    runner.train(experiment.load({**REACH, "sac": {**REACH["sac"], "policy_hidden": [16, 16]},
                                  "train": {**REACH["train"], "init_from": str(tmp_path / "first")}}),
                 tmp_path / "other", progress=False, max_chunks=0)
  with pytest.raises(FileNotFoundError, match="no checkpoints directory"):
    runner.train(_cfg(init_from=str(tmp_path / "nowhere")), tmp_path / "none", progress=False,
                 max_chunks=0)
  assert not (tmp_path / "none").exists()  # refused before anything was written
  from mjxdoor import cli
  exp_file = _write_experiment(tmp_path / "reach.toml", init_from=str(tmp_path / "nowhere"))
  assert cli.main(["train", str(exp_file), "--out", str(tmp_path / "cli"), "--quiet"]) == 2
  assert not (tmp_path / "cli").exists()


def test_existing_run_is_never_overwritten(tmp_path):
  runner.train(_cfg(total_env_steps=1000), tmp_path / "run", progress=False)
  with pytest.raises(ValueError, match="already holds a run"):
    runner.train(_cfg(total_env_steps=1000), tmp_path / "run", progress=False)


def _write_experiment(path, **train):
  cfg = _cfg(**train)
  path.write_text(experiment.dumps(cfg), encoding="utf-8")
  return path


def test_sigkill_loses_nothing_saved(tmp_path):
  exp_file = _write_experiment(tmp_path / "reach.toml", total_env_steps=40000,
                               checkpoint_every=640)
  out = tmp_path / "killed"
  cmd = [sys.executable, "-m", "mjxdoor.cli", "train", str(exp_file), "--out", str(out), "--quiet"]
  proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
  ckpt_dir = out / "checkpoints"
  deadline = time.time() + 240
  while time.time() < deadline:
    steps = [p for p in ckpt_dir.glob("*") if p.name.isdigit()] if ckpt_dir.exists() else []
    if len(steps) >= 2:
      break
    time.sleep(0.5)
  proc.send_signal(signal.SIGKILL)
  proc.wait()
  saved = Checkpointer(ckpt_dir).all_steps()
  assert saved, "no checkpoint was written before the kill"
  # TensorBoard kept the rows logged before the kill (flushed with each one), as the CSV did.
  events = list((out / "tb").glob("events.*"))
  assert events and events[0].stat().st_size > 500, [e.stat().st_size for e in events]
  # Resume (shorter total so the test ends) from the last complete checkpoint.
  cfg_text = (out / "config.toml").read_text().replace("total_env_steps = 40000",
                                                       f"total_env_steps = {max(saved) + 640}")
  (out / "config.toml").write_text(cfg_text)
  resumed = runner.train(None, out, resume=True, progress=False)
  assert resumed["finished"] and resumed["env_steps"] >= max(saved) + 640
  rows = (out / "metrics.csv").read_text().strip().splitlines()[1:]
  steps = [float(r.split(",")[0]) for r in rows]
  assert steps == sorted(steps) and len(set(steps)) == len(steps)  # no duplicated rows


def test_two_devices_learn_like_one():
  code = (
      "import mjxdoor, jax, json\n"
      "from agents.sac import runner\n"
      "from tests.test_training import _cfg\n"
      "import tempfile\n"
      "r = runner.train(_cfg(), tempfile.mkdtemp(), progress=False)\n"
      "print(json.dumps({'devices': len(r['trainer'].devices), 'reward': r['last']['reward']}))\n")
  results = {}
  for n in (1, 2):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n} "
               "--xla_cpu_use_fusion_emitters=false", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    import json
    results[n] = json.loads(out.stdout.strip().splitlines()[-1])
  assert results[1]["devices"] == 1 and results[2]["devices"] == 2
  assert results[2]["reward"] > -0.3 and results[1]["reward"] > -0.3
  assert abs(results[1]["reward"] - results[2]["reward"]) < 0.1, results


@pytest.mark.parametrize("sets, match", [
    (["train.num_envz=4"], "unknown key"),
    (["sac.batch_size=12.5"], "integer"),
    (["sac.tau=2.0"], "tau"),
    (["env.doors.width_range=[1.5, 0.8]"], "doors.width_range"),
    (["experiment.env=door_sliding"], "unknown environment"),
])
def test_bad_experiment_values_are_rejected(sets, match):
  with pytest.raises(ValueError, match=match):
    experiment.load("paper_push_ccw", sets)


def test_cli_rejects_unknown_experiment():
  out = subprocess.run([sys.executable, "-m", "mjxdoor.cli", "train", "no_such_experiment"],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
  assert out.returncode == 2 and "no experiment file" in out.stderr


def test_run_stops_at_the_first_evaluation_that_reaches_the_target(tmp_path, monkeypatch):
  calls = []

  def fake_grid_evaluator(env, act, tc):
    def evaluate(params, rng):
      calls.append(1)
      rate = 0.5 if len(calls) == 1 else 0.97  # the second evaluation reaches 0.95
      return {"success_rate": np.full((1, 1), rate), "mean_time_s": np.full((1, 1), 3.0),
              "collision_rate": np.zeros((1, 1))}
    return evaluate

  monkeypatch.setattr(runner, "_grid_evaluator", fake_grid_evaluator)
  monkeypatch.setattr(runner, "format_grid", lambda res, w, y: "grid")
  cfg = _cfg(eval_every=640, checkpoint_every=0, stop_at_success=0.95)
  result = runner.train(cfg, tmp_path / "run", progress=False)
  # Chunks are 640 steps: evaluations at 640 (0.5) and 1,280 (0.97), then stop, not 6,400.
  assert result["env_steps"] == 1280 and result["finished"]
  assert result["target_reached"]["env_steps"] == 1280
  import json
  saved = json.loads((tmp_path / "run" / "target_reached.json").read_text())
  assert saved["grid_success"] == pytest.approx(0.97)
  # Two periodic evaluations; the final result reuses the one made at the stopping step.
  assert len(calls) == 2
  assert result["grid_success"] == pytest.approx(0.97)


def test_every_opening_type_must_reach_the_target(tmp_path, monkeypatch):
  from mjxdoor.door_types import OpeningType
  rates = iter([[1.0, 1.0, 0.5, 0.5],      # mean 0.75 reaches 0.7, but two types do not
                [0.97, 0.96, 0.95, 0.98]])  # every type does

  def fake_grid_evaluator(env, act, tc):
    def evaluate(params, rng):
      r = np.asarray(next(rates))
      return {"success_rate": r, "mean_time_s": np.full(4, 2.0), "collision_rate": np.zeros(4)}
    return evaluate

  monkeypatch.setattr(runner, "_eval_openings", lambda env: tuple(OpeningType))
  monkeypatch.setattr(runner, "_grid_evaluator", fake_grid_evaluator)
  monkeypatch.setattr(runner, "_format_grids", lambda res, openings, tc: "grids")
  cfg = _cfg(eval_every=640, checkpoint_every=0, stop_at_success=0.7)
  result = runner.train(cfg, tmp_path / "run", progress=False)
  assert result["target_reached"]["env_steps"] == 1280  # not at 640
  assert result["grid_success_by_type"] == {o.value: pytest.approx(r) for o, r in
                                            zip(OpeningType, [0.97, 0.96, 0.95, 0.98])}
  with open(tmp_path / "run" / "eval.csv", newline="", encoding="utf-8") as f:
    rows = list(csv.DictReader(f))
  assert [float(r["grid_success_min"]) for r in rows] == pytest.approx([0.5, 0.95])
  assert float(rows[0]["success_pull_cw"]) == pytest.approx(0.5)


def test_stop_at_success_out_of_range_is_rejected():
  with pytest.raises(ValueError, match="stop_at_success"):
    experiment.load("paper_push_ccw", ["train.stop_at_success=1.5"])
  with pytest.raises(ValueError, match="eval_initial_angle"):
    experiment.load("paper_push_ccw", ["train.eval_initial_angle=-0.1"])
  # The training grid hands the angle to the evaluator, which refuses one past open_angle.
  cfg = experiment.load("paper_push_ccw", ["train.eval_initial_angle=2.0"])
  with pytest.raises(ValueError, match="initial_angle 2.0"):
    runner._grid_evaluator(cfg.make_env(), lambda p, o: o[..., :9], cfg.train)  # pylint: disable=protected-access


def _free_port() -> int:
  import socket
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


def test_two_processes_train_one_run_through_jax_distributed(tmp_path):
  """Multi-host in miniature: two CPU processes of one device each form one 2-device mesh."""
  exp_file = _write_experiment(tmp_path / "reach.toml", checkpoint_every=3200)
  out, port = tmp_path / "run", _free_port()
  env = dict(os.environ, JAX_PLATFORMS="cpu",
             XLA_FLAGS="--xla_force_host_platform_device_count=1 --xla_cpu_use_fusion_emitters=false")
  procs = [subprocess.Popen(
      [sys.executable, "-m", "mjxdoor.cli", "train", str(exp_file), "--out", str(out), "--quiet",
       "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
       "--process-id", str(i)], cwd=REPO, env=env, stdout=subprocess.PIPE,
      stderr=subprocess.PIPE, text=True) for i in range(2)]
  outputs = [p.communicate(timeout=600) for p in procs]
  for p, (stdout, stderr) in zip(procs, outputs):
    assert p.returncode == 0, stderr[-3000:]
  assert "6,400 environment steps" in outputs[0][0]
  assert "environment steps" not in outputs[1][0]  # only process 0 reports
  import csv
  rows = list(csv.DictReader(open(out / "metrics.csv", encoding="utf-8")))
  steps = [int(float(r["env_steps"])) for r in rows]
  assert steps == sorted(set(steps)) and steps[-1] == 6400  # written once, by one process
  assert float(rows[-1]["reward"]) > -0.3  # it learned (random steering: about -0.55)
  assert Checkpointer(out / "checkpoints").latest_step() == 6400
