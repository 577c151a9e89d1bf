"""Train brax's own SAC on a door environment for a wall-clock budget (the baseline of the
SAC issue), and plot its success against ours on one time axis.

brax 0.14.2 calls ``jax.device_put_replicated``, which jax 0.10 removed; ``_restore_replicate``
puts it back (replicate onto the given devices) before brax's trainer is imported.
Success for brax is its deterministic evaluation's ``eval/episode_opened``: the share of its
evaluation episodes (random widths and yaws) whose door opened — our env's ``opened`` metric
is 1 on exactly that step.
"""
from __future__ import annotations

import csv
import json
import pathlib
import time

# brax's recommended SAC settings for MJX tasks (MuJoCo Playground's brax SAC config).
BRAX_SETTINGS = dict(num_envs=128, batch_size=512, grad_updates_per_step=8,
                     learning_rate=1e-3, discounting=0.99, normalize_observations=True,
                     reward_scaling=1.0, min_replay_size=8192, max_replay_size=1_048_576,
                     num_eval_envs=128, deterministic_eval=True)


class _Budget(Exception):
  pass


def _restore_replicate():
  import jax
  if hasattr(jax, "device_put_replicated"):
    return
  import jax.numpy as jnp
  from jax.sharding import Mesh, NamedSharding, PartitionSpec

  def device_put_replicated(x, devices):
    mesh = Mesh(list(devices), ("d",))
    put = lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)),
                                   NamedSharding(mesh, PartitionSpec("d")))
    return jax.tree.map(put, x)

  jax.device_put_replicated = device_put_replicated


def run_brax_sac(env_name: str, budget_s: float, out_dir, num_timesteps: int = 20_000_000,
                 num_evals: int = 40, env_overrides: dict | None = None,
                 **overrides) -> list[dict]:
  """Train until ``budget_s`` of wall clock has passed; returns the evaluation curve.
  ``env_overrides`` go to ``envs.make`` (the comparison uses the environment as registered)."""
  _restore_replicate()
  import envs
  from brax.training.agents.sac import train as sac
  env = envs.make(env_name, **(env_overrides or {}))
  settings = {**BRAX_SETTINGS, **overrides}
  curve: list[dict] = []
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  record = lambda: (out / "brax_sac_curve.json").write_text(
      json.dumps({"settings": settings, "curve": curve}, indent=1))
  t0 = time.perf_counter()

  def progress(step, metrics):
    wall = time.perf_counter() - t0
    curve.append({"env_steps": int(step), "wall_s": wall,
                  "success": float(metrics.get("eval/episode_opened", float("nan")))})
    print(f"brax SAC: {step:,} steps, {wall:.0f} s, success {curve[-1]['success']:.2f}",
          flush=True)
    record()  # after every evaluation, so a run cut short keeps its curve
    if wall > budget_s:
      raise _Budget

  try:
    sac.train(environment=env, num_timesteps=num_timesteps,
              episode_length=env.config.episode.steps, num_evals=num_evals,
              progress_fn=progress, seed=0, **settings)
  except _Budget:
    pass
  record()
  return curve


def plot_comparison(ours_eval_csv, brax_curve: list[dict], png_path) -> None:
  """Success against wall-clock time: our grid evaluations (and, from the ``metrics.csv``
  beside them, our training episodes' success rate) and brax's evaluations."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  with open(ours_eval_csv, newline="", encoding="utf-8") as f:
    ours = [(float(r["wall_s"]), float(r["grid_success"])) for r in csv.DictReader(f)]
  metrics_csv = pathlib.Path(ours_eval_csv).with_name("metrics.csv")
  training = []
  if metrics_csv.exists():
    with open(metrics_csv, newline="", encoding="utf-8") as f:
      training = [(float(r["wall_s"]), float(r["success_rate"])) for r in csv.DictReader(f)]
  fig, ax = plt.subplots(figsize=(7, 4))
  if training:
    ax.plot(*zip(*training), "-", color="C0", alpha=0.5, lw=1,
            label="mjxdoor SAC (training episodes, stochastic)")
  if ours:
    ax.plot(*zip(*ours), "o-", color="C0", label="mjxdoor SAC (grid success)")
  if brax_curve:
    ax.plot([c["wall_s"] for c in brax_curve], [c["success"] for c in brax_curve], "s-",
            color="C1", label="brax SAC (eval success)")
  ax.axhline(0.9, color="grey", lw=0.8, ls="--")
  ax.set_xlabel("wall-clock time (s, compile included)")
  ax.set_ylabel("success rate")
  ax.set_ylim(-0.02, 1.02)
  ax.grid(alpha=0.3)
  ax.legend()
  fig.tight_layout()
  fig.savefig(png_path, dpi=110)
  plt.close(fig)
