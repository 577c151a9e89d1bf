"""Learning-curve PNGs from a run's metrics CSV."""
from __future__ import annotations

import csv
import math


def read_csv(path) -> dict[str, list[float]]:
  with open(path, newline="", encoding="utf-8") as f:
    rows = list(csv.DictReader(f))
  cols: dict[str, list[float]] = {}
  for row in rows:
    for k, v in row.items():
      try:
        cols.setdefault(k, []).append(float(v) if v not in ("", None) else math.nan)
      except ValueError:
        cols.setdefault(k, []).append(math.nan)
  return cols


def plot_curves(metrics_csv, png_path, eval_csv=None, title: str = "") -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  m = read_csv(metrics_csv)
  x = m.get("env_steps", [])
  panels = [("success_rate", "episode success (training)"), ("reward", "reward per step"),
            ("critic_loss", "critic loss"), ("alpha", "entropy coefficient α")]
  fig, axes = plt.subplots(2, 2, figsize=(11, 7))
  for ax, (key, label) in zip(axes.ravel(), panels):
    if key in m:
      ax.plot(x, m[key], lw=1.2, label="training")
    if key == "success_rate" and eval_csv is not None:
      e = read_csv(eval_csv)
      if e.get("env_steps"):
        ax.plot(e["env_steps"], e["grid_success"], "o-", label="grid evaluation")
      ax.legend()
      ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("environment steps")
    ax.set_title(label)
    ax.grid(alpha=0.3)
  if title:
    fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(png_path, dpi=110)
  plt.close(fig)
