"""Episodes of each controller: the RL policy in MJX (batched) or on the MuJoCo C robot, and APF.

Every episode becomes a plain dict with the fields of ``mjxdoor.sim.run_policy.EpisodeResult``
(None where a simulator does not measure a quantity) and its seed.
"""
from __future__ import annotations

import dataclasses
import importlib
import pathlib
import tempfile

import numpy as np

from mjxdoor.benchmark import config as bconfig
from mjxdoor.benchmark.config import BenchmarkConfig

APF_MODULE = "mjxdoor.sim.apf_run"


def resolve_policy(path, out_dir=None) -> pathlib.Path:
  """An exported ``.npz`` for ``path`` (a file, or a run directory exported on the fly), or
  the shipped default; ``ValueError`` telling what to do when there is none."""
  if path is None:
    default = bconfig.DEFAULT_POLICY
    if not default.is_file():
      raise ValueError(
          f"no policy: the shipped default {default} is not there. Pass --policy FILE "
          "(an exported .npz or a run directory), or train and export one: "
          "`mjxdoor train experiments/paper_push_ccw.toml && mjxdoor export runs/paper_push_ccw "
          f"--out {default}`; or benchmark APF alone with --controllers apf")
    return default
  p = pathlib.Path(path)
  if p.is_dir():
    if (p / "policy.npz").is_file():
      return p / "policy.npz"
    if (p / "checkpoints").is_dir():
      from agents.sac import runner
      out = pathlib.Path(out_dir or tempfile.mkdtemp()) / "policy.npz"
      return runner.export_checkpoint(p, out=out)
    raise ValueError(f"policy {p}: a directory with neither policy.npz nor checkpoints/")
  if not p.is_file():
    raise ValueError(f"policy {p}: no such file")
  return p


def load_policy(path):
  from mjxdoor.onboard import Policy
  return Policy.load(path)  # PolicyFileError (a ValueError) names what is wrong


def apf_function():
  """``run_st4_apf``, or ``ValueError`` if the APF runner is not installed yet."""
  try:
    apf_run = importlib.import_module(APF_MODULE)
  except ModuleNotFoundError as e:
    if e.name != APF_MODULE:
      raise
    raise ValueError(f"controller 'apf' is not available: {APF_MODULE} (run_st4_apf) is not "
                     "in this installation yet; benchmark the RL policy alone with "
                     "--controllers rl-c") from None
  return apf_run.run_st4_apf


def episode_record(result, seed: int, episode: int) -> dict:
  return dataclasses.asdict(result) | {"seed": seed, "episode": episode}


def c_episode(controller: str, cfg: BenchmarkConfig, opening: str, width: float, yaw: float,
              seed: int, policy=None, video=None) -> dict:
  """One episode on the MuJoCo C robot (``rl-c`` or ``apf``)."""
  from mjxdoor import door_model
  door = door_model.of(cfg.door_dynamics, width, seed)  # the same door for both controllers
  if controller == "rl-c":
    from mjxdoor.sim import run_policy
    r = run_policy.run_episode(policy, width, yaw, opening, steps=cfg.steps, seed=seed,
                               handle=cfg.handle, video=video, door=door,
                               hold_time=cfg.hold_time)
  elif controller == "apf":
    r = apf_function()(width, yaw, opening=opening, handle=cfg.handle, seed=seed,
                       steps=cfg.steps, video=video, door=door, hold_time=cfg.hold_time)
  else:
    raise ValueError(f"{controller!r} does not run on the MuJoCo C robot")
  return episode_record(r, seed, seed - cfg.seed)


def mjx_episodes(cfg: BenchmarkConfig, opening: str, policy) -> list[list[dict]]:
  """All cells' episodes of the policy in one batched MJX program (width-major cell order)."""
  import jax
  import envs
  from agents.evaluate import make_grid_evaluator
  from mjxdoor.sim.run_policy import EpisodeResult
  from mjxdoor.benchmark.sim2sim import jax_act, policy_env_settings
  env = envs.make(f"door_{opening}", handle=cfg.handle, **{
      "episode.steps": cfg.steps, "episode.hold_time": cfg.hold_time,
      "doors.start_postures": cfg.start_postures, "doors.dynamics": cfg.door_dynamics,
      **policy_env_settings(policy)})
  evaluate = make_grid_evaluator(env, jax_act(policy), cfg.widths, cfg.yaws, cfg.episodes,
                                 per_episode=True, start_postures=bool(cfg.start_postures))
  r = jax.tree.map(np.asarray, evaluate(None, jax.random.PRNGKey(cfg.seed)))
  # MJX gives the peaks of the wrist's load (over every substep), not the robot's per-period means.
  empty = {f.name: None for f in dataclasses.fields(EpisodeResult)}
  cells = []
  for c in range(r["width"].size):
    eps = []
    for e in range(cfg.episodes):
      ok = bool(r["episode_success"][c, e] > 0)
      eps.append(empty | {
          "success": ok, "time_to_open_s": float(r["episode_time_s"][c, e]) if ok else None,
          "collided": bool(r["episode_collision"][c, e] > 0),
          "final_angle": float(r["episode_door_angle"][c, e]),
          "steps": int(r["episode_steps"][c, e]),
          "mean_joint_effort": float(r["episode_joint_effort"][c, e]),
          "mean_joint_acc": float(r["episode_joint_acc"][c, e]),
          "mean_joint7_acc": float(r["episode_joint7_acc"][c, e]),
          "peak_force": float(r["episode_peak_force"][c, e]),
          "peak_torque": float(r["episode_peak_torque"][c, e]),
          # one key for the batch: PRNGKey(seed) split over every world of the grid
          "seed": cfg.seed, "episode": e})
    cells.append(eps)
  return cells
