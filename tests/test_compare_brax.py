"""The brax-SAC baseline of the SAC issue: brax's own trainer runs on our door environment
(with ``jax.device_put_replicated`` restored for jax >= 0.10), stops at its wall-clock
budget, keeps its curve, and is plotted beside our run."""
import json

import jax
import numpy as np

from mjxdoor import compare_brax


def test_device_put_replicated_is_restored_as_a_copy_per_device():
  compare_brax._restore_replicate()  # pylint: disable=protected-access
  out = jax.device_put_replicated({"w": np.arange(3.0)}, jax.local_devices())
  assert out["w"].shape == (len(jax.local_devices()), 3)
  np.testing.assert_array_equal(np.asarray(out["w"])[0], np.arange(3.0))


def test_brax_sac_trains_on_the_door_and_its_curve_is_plotted_beside_ours(tmp_path):
  curve = compare_brax.run_brax_sac(
      "door_push_ccw", 600, tmp_path / "brax", num_timesteps=64, num_evals=1,
      env_overrides={"episode.steps": 3}, num_envs=2, batch_size=8, min_replay_size=16,
      max_replay_size=128, num_eval_envs=2, grad_updates_per_step=1)
  # One evaluation, at the end: it stepped our environment 64 times. (brax traces its
  # evaluation anew once the parameters have trained, so an evaluation before training as
  # well would compile a second program: ~60 s on the 2-core machine, cold.)
  assert [c["env_steps"] for c in curve] == [64]
  assert all(0.0 <= c["success"] <= 1.0 for c in curve)
  saved = json.loads((tmp_path / "brax" / "brax_sac_curve.json").read_text())
  assert saved["curve"] == curve and saved["settings"]["num_envs"] == 2
  ours = tmp_path / "ours"
  ours.mkdir()
  (ours / "eval.csv").write_text("env_steps,wall_s,grid_success\n51200,110.0,0.92\n102400,113.0,1.0\n")
  (ours / "metrics.csv").write_text("env_steps,wall_s,success_rate\n25600,105.0,0.12\n51200,108.0,0.79\n")
  png = tmp_path / "comparison.png"
  compare_brax.plot_comparison(ours / "eval.csv", curve, png)
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_the_budget_stops_brax_at_the_evaluation_that_passes_it_and_keeps_the_curve(tmp_path, monkeypatch):
  from brax.training.agents.sac import train as sac
  calls = []

  def fake_train(progress_fn, num_timesteps, **kw):
    for step in range(0, num_timesteps + 1, 10):
      calls.append(step)
      progress_fn(step, {"eval/episode_opened": step / num_timesteps})

  monkeypatch.setattr(sac, "train", fake_train)
  clock = iter(float(t) for t in range(0, 1000, 7))  # 7 s between readings
  monkeypatch.setattr(compare_brax.time, "perf_counter", lambda: next(clock))
  curve = compare_brax.run_brax_sac("door_push_ccw", 20.0, tmp_path, num_timesteps=100,
                                    env_overrides={"episode.steps": 3})
  # Readings at 7, 14, 21 s after the start: the third passes 20 s, and training ends there.
  assert calls == [0, 10, 20] and [c["wall_s"] for c in curve] == [7.0, 14.0, 21.0]
  assert json.loads((tmp_path / "brax_sac_curve.json").read_text())["curve"] == curve
