"""Run a benchmark: every controller × opening × grid cell × episode, then the cell records.

A cell record holds the controller, opening, handle, width, yaw, episodes, success_rate,
collision_rate, mean_time_s / std_time_s (mean and population standard deviation over the
successful episodes; None if none), the
interaction metrics (mean over the cell's episodes of each episode's value; None where the
simulator does not measure them: MJX gives the wrist's peaks over every substep, not its
per-period means) and the episodes.
"""
from __future__ import annotations

import datetime
import pathlib
import platform
import sys
import time

import numpy as np
from tqdm import tqdm

from mjxdoor import provenance
from mjxdoor.benchmark import controllers as ctl
from mjxdoor.benchmark.config import RL_CONTROLLERS, BenchmarkConfig

# The interaction metrics of the paper's real-world comparison, named as EpisodeResult names them.
INTERACTION_METRICS = ("mean_force", "peak_force", "mean_torque", "peak_torque",
                       "mean_joint_effort", "mean_joint_acc", "mean_joint7_acc")


def _mean(values) -> float | None:
  values = [v for v in values if v is not None and np.isfinite(v)]
  return float(np.mean(values)) if values else None


def cell_record(controller: str, opening: str, handle: str, width: float, yaw: float,
                episodes: list[dict]) -> dict:
  times = [e["time_to_open_s"] for e in episodes if e["success"]]
  rec = {"controller": controller, "opening": opening, "handle": handle, "width": width,
         "yaw": yaw, "episodes": len(episodes),
         "success_rate": float(np.mean([e["success"] for e in episodes])),
         "collision_rate": float(np.mean([e["collided"] for e in episodes])),
         "mean_time_s": float(np.mean(times)) if times else None,
         "std_time_s": float(np.std(times)) if times else None}
  for m in INTERACTION_METRICS:
    rec[m] = _mean(e.get(m) for e in episodes)
  rec["per_episode"] = episodes
  return rec


def cpu_model() -> str:
  try:
    for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
      if line.startswith("model name"):
        return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or platform.machine()


def preflight(cfg: BenchmarkConfig, out_dir=None):
  """Everything that can fail before the first episode: the policy file and APF's presence."""
  policy, policy_path = None, None
  if any(c in RL_CONTROLLERS for c in cfg.controllers):
    policy_path = ctl.resolve_policy(cfg.policy, out_dir)
    policy = ctl.load_policy(policy_path)
  if "apf" in cfg.controllers:
    ctl.apf_function()
  return policy, policy_path


def run(cfg: BenchmarkConfig, out_dir=None, progress: bool = True, video_dir=None,
        command: str | None = None) -> dict:
  """Runs the benchmark; with ``out_dir`` writes grid.json, grid.md and grid.png there.

  ``video_dir``: also write a video of each C controller's first episode in every cell.
  """
  policy, policy_path = preflight(cfg, out_dir)
  cells = [(w, y) for w in cfg.widths for y in cfg.yaws]  # width-major, as the MJX evaluator
  total = len(cfg.controllers) * len(cfg.openings) * len(cells) * cfg.episodes
  records, wall = [], {}
  bar = tqdm(total=total, unit="episode", disable=not progress, dynamic_ncols=True)
  try:
    for opening in cfg.openings:
      for controller in cfg.controllers:
        t0 = time.perf_counter()
        bar.set_description(f"{controller} {opening}")
        if controller == "rl-mjx":
          bar.set_postfix_str("one batched MJX program (compiling)")
          per_cell = ctl.mjx_episodes(cfg, opening, policy)
          bar.update(len(cells) * cfg.episodes)
        else:
          per_cell = []
          for w, y in cells:
            bar.set_postfix_str(f"{w:g} m, yaw {y:+.2f}")
            eps = []
            for e in range(cfg.episodes):
              video = None
              if video_dir and e == 0:
                video = pathlib.Path(video_dir) / f"{controller}_{opening}_w{w:g}_y{y:+.2f}.gif"
              eps.append(ctl.c_episode(controller, cfg, opening, w, y, cfg.seed + e, policy, video))
              bar.update(1)
            per_cell.append(eps)
        wall[f"{controller}/{opening}"] = time.perf_counter() - t0
        records += [cell_record(controller, opening, cfg.handle, w, y, eps)
                    for (w, y), eps in zip(cells, per_cell)]
  finally:
    bar.close()
  meta = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
          "commit": provenance.commit(), "cpu": cpu_model(), "python": sys.version.split()[0],
          "command": command, "config": cfg.to_dict(), "wall_s": wall,
          "policy": None if policy is None else {
              "path": str(policy_path), "checksum": policy.metadata.get("checksum"),
              "env": (policy.metadata.get("env") or {}).get("name"),
              "provenance": policy.metadata.get("provenance")}}
  if "rl-mjx" in cfg.controllers:
    import jax
    meta["jax_device"] = str(jax.devices()[0].device_kind)
  result = {"meta": meta, "cells": records}
  if out_dir is not None:
    from mjxdoor.benchmark import report
    report.write_all(result, out_dir)
  return result


def episode_video(controller: str, cfg: BenchmarkConfig, width: float, yaw: float, path,
                  seed: int | None = None, opening: str | None = None) -> dict:
  """One episode of a C controller (``rl-c`` or ``apf``) written as a video; its record."""
  if controller not in ("rl-c", "apf"):
    raise ValueError(f"render runs on the MuJoCo C robot: controller 'rl-c' or 'apf', "
                     f"not {controller!r}")
  cfg = cfg.replace(controllers=(controller,), widths=(width,), yaws=(yaw,),
                    openings=(opening or cfg.openings[0],))
  policy, _ = preflight(cfg)
  return ctl.c_episode(controller, cfg, cfg.openings[0], width, yaw,
                       cfg.seed if seed is None else seed, policy, video=path)


def summary(result: dict) -> str:
  from mjxdoor.benchmark import report
  return report.markdown(result)

