"""The host side of a training run: progress, metrics files, evaluation, checkpoints, resume.

The loop itself (``agents.sac.loop``: chunks, and when to evaluate, checkpoint and stop)
writes nothing; ``train`` hands it callbacks that log, evaluate and checkpoint between
compiled chunks (``Trainer.run_chunk``). A run
directory holds ``config.toml``, ``metrics.csv``, ``eval.csv``, ``eval_grid.json``,
``tb/`` (TensorBoard), ``checkpoints/`` and, at the end, ``curves.png``.

``wall_s`` in both CSVs counts the whole run: a resumed run continues from the ``wall_s`` of
the row at the checkpoint it resumed from (its restart itself is not counted). TensorBoard
events are flushed with every metrics row, so a killed run keeps what it logged.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
import time
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from tqdm import tqdm

from agents import plots
from agents.background_compile import BackgroundCompiled
from agents.checkpoint import Checkpointer, first_line, quiet_orbax, saved_leaves
from agents.evaluate import format_grid, make_grid_evaluator, split_by_opening
from agents.sac import loop
from agents.sac.train import Trainer
from envs.config import nest_legacy_keys
from mjxdoor import distributed
from mjxdoor import experiment as exp
from mjxdoor import export
from mjxdoor.onboard import layout

METRIC_COLUMNS = ("env_steps", "grad_steps", "wall_s", "env_steps_per_s", "grad_steps_per_s",
                  "episodes", "success_rate", "time_to_open", "collision_rate", "nonfinite",
                  "reward", "critic_loss", "actor_loss", "alpha", "entropy", "q_mean")
EVAL_COLUMNS = ("env_steps", "wall_s", "grid_success", "grid_time_s", "grid_collision")


class _CsvLog:
  """Append-only CSV that, on resume, drops rows written after the restored checkpoint."""

  def __init__(self, path: pathlib.Path, columns, resume_step: int | None, enabled=True):
    self.path, self.columns, self.enabled = path, list(columns), enabled
    if not enabled:  # another process of a multi-host run writes the files
      return
    if resume_step is not None and path.exists():
      with open(path, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if float(r["env_steps"]) <= resume_step]
      self._write_all(rows)
    elif not path.exists() or resume_step is None:
      self._write_all([])

  def last(self, column: str) -> float:
    """``column`` of the last row (0 for none): where a resumed run's counters go on from."""
    if not self.enabled or not self.path.exists():
      return 0.0
    with open(self.path, newline="", encoding="utf-8") as f:
      rows = list(csv.DictReader(f))
    return float(rows[-1][column]) if rows else 0.0

  def _write_all(self, rows):
    with open(self.path, "w", newline="", encoding="utf-8") as f:
      w = csv.DictWriter(f, self.columns)
      w.writeheader()
      w.writerows(rows)

  def append(self, row: dict):
    if not self.enabled:
      return
    with open(self.path, "a", newline="", encoding="utf-8") as f:
      csv.DictWriter(f, self.columns, extrasaction="ignore").writerow(row)


def _tensorboard(run_dir):
  try:
    from tensorboardX import SummaryWriter
  except ImportError:  # optional: CSV and PNG remain
    return None
  return SummaryWriter(str(run_dir / "tb"))


def _eval_openings(env) -> tuple:
  """The opening types the grid is evaluated on: every type the environment trains on."""
  return tuple(env.config.openings) if hasattr(env, "reset_to") else ()


LEARNER_FIELDS = ("policy_params", "q_params", "target_q_params", "log_alpha",
                  "policy_opt_state", "q_opt_state", "alpha_opt_state", "normalizer")
"""What ``train.init_from`` carries over: the TrainState's first fields (checkpoints store
the state's leaves in field order, so these are the first leaves saved)."""


def grown_inputs(env, run_dir) -> int:
  """How many inputs this run's observation adds to that of the run in ``run_dir`` (its
  ``config.toml``): the wrist wrench (``env.observation.wrench``) is the one input a warm
  start can grow into; dropping it or changing anything else is refused by ``warm_start``.
  The old run's ``[env]`` may name it either way: ``[env.observation] wrench``, or
  ``observe_wrench`` as runs written before the groups did (``envs.config.LEGACY_KEYS``)."""
  path = pathlib.Path(run_dir) / "config.toml"
  try:
    old = tomllib.loads(path.read_text(encoding="utf-8")).get("env", {})
  except (OSError, tomllib.TOMLDecodeError) as e:
    raise ValueError(f"train.init_from {run_dir}: cannot read its config.toml ({e})") from e
  observation = getattr(getattr(env, "config", None), "observation", None)  # door envs only
  now = bool(getattr(observation, "wrench", False))
  before = bool(nest_legacy_keys(old).get("observation", {}).get("wrench", False))
  if before and not now:
    raise ValueError(f"train.init_from {run_dir} observes the wrist wrench; this run does "
                     "not (set env.observation.wrench = true)")
  return layout.WRENCH_SIZE if now and not before else 0


def _grow(old: np.ndarray, shape: tuple, grown: int) -> np.ndarray | None:
  """``old`` with ``grown`` zeros inserted after the 53 readings along the one axis where it
  is ``grown`` short of ``shape`` (a first-layer kernel, its optimiser moments, the
  normaliser's statistics); None if it differs from ``shape`` otherwise."""
  diff = [i for i, (a, b) in enumerate(zip(old.shape, shape)) if a != b]
  if grown <= 0 or old.ndim != len(shape) or len(diff) != 1 \
      or shape[diff[0]] - old.shape[diff[0]] != grown:
    return None
  return np.insert(old, [layout.OBS_SIZE] * grown, 0, axis=diff[0])


def warm_start(ts, run_dir, saved: dict, step: int, grown: int = 0):
  """``ts`` with the learner (``LEARNER_FIELDS``) of ``saved`` (``saved_leaves`` of the
  checkpoint at ``step`` in ``run_dir``). With ``grown`` inputs more than that run (the
  wrist wrench), their first-layer weights start at zero, so the warm-started networks
  compute what the saved ones did, and their normaliser starts at mean 0 and the spread
  ``layout.WRENCH_TYPICAL_SCALE``."""
  from agents.sac.train import TrainState  # pylint: disable=import-outside-toplevel
  names = [f.name for f in dataclasses.fields(TrainState)]
  if tuple(names[:len(LEARNER_FIELDS)]) != LEARNER_FIELDS:
    raise AssertionError("TrainState's field order changed: update LEARNER_FIELDS")
  learner = {k: getattr(ts, k) for k in LEARNER_FIELDS}
  leaves, treedef = jax.tree.flatten([learner[k] for k in LEARNER_FIELDS])
  new = []
  for i, x in enumerate(leaves):
    old = saved.get(f"{i:05d}")
    if getattr(x, "size", 1) == 0:  # never saved (orbax refuses empty arrays): nothing to carry
      new.append(x)
      continue
    if old is not None and old.shape != x.shape and old.dtype == x.dtype:
      old = _grow(np.asarray(old), x.shape, grown)
    if old is None or old.shape != x.shape or old.dtype != x.dtype:
      raise ValueError(
          f"train.init_from {run_dir} (step {step}) does not fit this run: its learner array "
          f"{i} is {None if old is None else (old.shape, str(old.dtype))}, this run's "
          f"{(x.shape, str(x.dtype))} (network sizes and the observation must match)")
    new.append(jax.device_put(old, x.sharding))
  learner = dict(zip(LEARNER_FIELDS, jax.tree.unflatten(treedef, new)))
  if grown:
    stats = learner["normalizer"]
    spread = jnp.asarray(layout.WRENCH_TYPICAL_SCALE, stats.m2.dtype)
    new_inputs = slice(layout.OBS_SIZE, layout.OBS_SIZE + grown)
    learner["normalizer"] = stats.replace(m2=stats.m2.at[new_inputs].set(
        spread ** 2 * jnp.maximum(stats.count - 1, 1)))
  return ts.replace(**learner)


def _eval_handles(env) -> tuple:
  """The handle types the grid's episodes cycle through (door environments only)."""
  return tuple(env.config.handles) if hasattr(env, "reset_to") else ()


def _judged_at_contact(env):
  """The world the training's grid is judged in: the training world, its collisions judged
  at contact as every benchmark judges them. A training world may judge them early
  (``episode.collision_clearance``). Judged under its envelope, the policy shipped before the
  current one read 0.81 on its last grid; at contact, in MJX and on the C robot alike, 1.00
  (``mjxdoor sim2sim``, 192 doors): the stop rule waited on a stricter judge than any
  benchmark's."""
  if not env.config.episode.collision_clearance:
    return env
  from envs.door_env import DoorEnv  # pylint: disable=import-outside-toplevel
  return DoorEnv(dataclasses.replace(
      env.config, episode=dataclasses.replace(env.config.episode, collision_clearance=0.0)))


def _grid_evaluator(env, act, tc):
  """The width × yaw grid evaluator, repeated for each opening type the environment draws
  (``door_any``: all four); door environments only (they can be reset to a cell)."""
  openings = _eval_openings(env)
  if not openings:
    return None
  tc.check_against(env.config)
  return make_grid_evaluator(_judged_at_contact(env), act, tc.eval_widths, tc.eval_yaws,
                             tc.eval_episodes,
                             psis=[(o.psi_x, o.psi_y) for o in openings],
                             start_postures=tc.eval_from_start_postures,
                             initial_angle=tc.eval_initial_angle)


def _format_grids(res, openings, tc) -> str:
  if len(openings) == 1:
    return format_grid(res, tc.eval_widths, tc.eval_yaws)
  return "\n\n".join(f"{o.value}:\n" + format_grid(r, tc.eval_widths, tc.eval_yaws)
                      for o, r in zip(openings, split_by_opening(res, len(openings))))


def evaluation_policy(trainer):
  """``act((policy_params, normaliser), obs) -> tanh(μ)``: the deterministic policy the grid
  evaluator runs. It closes over the network and the normalisation switch alone, the values
  its program is kept on disk under (``mjxdoor.program_cache``)."""
  policy, normalize = trainer.policy, trainer.sac.normalize_observations

  def act(params, obs):
    policy_params, stats = params
    mean, _ = policy.apply(policy_params, stats.normalize(obs) if normalize else obs)
    return jnp.tanh(mean)

  return act


def train(cfg: exp.ExperimentConfig | None, run_dir, resume: bool = False,
          progress: bool = True, max_chunks: int | None = None,
          from_checkpoint: int | None = None) -> dict:
  """Train ``cfg`` into ``run_dir`` (or continue the run there with ``resume``).

  ``max_chunks`` stops early (for tests and interruption experiments); a stopped run is
  continued with ``resume=True``, from its newest checkpoint or from ``from_checkpoint``
  (a step: the newer checkpoints are moved to ``RUN_DIR/set_aside/``, never deleted).
  """
  t_start = time.perf_counter()  # the wall-clock budget counts compilation too
  primary = distributed.is_primary()  # process 0 writes files; all take part in checkpoints
  run_dir = pathlib.Path(run_dir)
  config_path = run_dir / "config.toml"
  ckpt_dir = run_dir / "checkpoints"
  if resume:
    if not config_path.exists():
      raise ValueError(f"nothing to resume in {run_dir}: no config.toml")
    cfg = exp.load(str(config_path))
  elif cfg is None:
    raise ValueError("train() needs a config unless resuming")
  if from_checkpoint is not None and not resume:
    raise ValueError("--from-checkpoint goes with --resume")
  # A missing or unreadable init_from is refused before anything is built, compiled or written.
  warm = (saved_leaves(pathlib.Path(cfg.train.init_from) / "checkpoints")
          if cfg.train.init_from and not resume else None)
  if not resume:
    if ckpt_dir.exists() and any(ckpt_dir.iterdir()):
      raise ValueError(f"{run_dir} already holds a run; resume it (--resume) or choose "
                       "another --out, so nothing saved is overwritten")
    run_dir.mkdir(parents=True, exist_ok=True)
    if primary:
      config_path.write_text(exp.dumps(cfg), encoding="utf-8")
  tc = cfg.train
  env = cfg.make_env()
  trainer = Trainer(env, cfg.sac, tc)
  ts = trainer.init(jax.random.PRNGKey(tc.seed))
  if warm is not None:  # before the checkpointer opens: a learner that does not fit leaves nothing open
    ts = warm_start(ts, tc.init_from, *warm, grown=grown_inputs(env, tc.init_from))
  ckpt = Checkpointer(ckpt_dir, tc.max_checkpoints, tc.checkpoint_replay_buffer)
  resume_step = None
  if resume and (ckpt.latest_step() is not None or from_checkpoint is not None):
    ts, resume_step = ckpt.restore(ts, from_checkpoint)
    aside = ckpt.set_aside_after(resume_step) if primary else None
    if aside is not None:
      print(f"mjxdoor: resuming from checkpoint {resume_step}; the newer checkpoints were "
            f"moved to {aside}", flush=True)
  metrics_log = _CsvLog(run_dir / "metrics.csv", METRIC_COLUMNS, resume_step, primary)
  openings = _eval_openings(env)
  per_type = [f"success_{o.value}" for o in openings] if len(openings) > 1 else []
  handles = _eval_handles(env)
  per_handle = ([f"success_{h.value}" for h in handles]
                if len(handles) > 1 and tc.eval_episodes >= len(handles) else [])
  eval_log = _CsvLog(run_dir / "eval.csv",
                     EVAL_COLUMNS + ("grid_success_min", *per_type, *per_handle),
                     resume_step, primary)
  writer = _tensorboard(run_dir) if primary else None

  evaluator = _grid_evaluator(env, evaluation_policy(trainer), tc)
  if (tc.compile_eval_early and evaluator is not None and max_chunks is None
      and jax.process_count() == 1):
    # Compile the evaluator beside the training chunk rather than at the first evaluation
    # (a run cut short by max_chunks does not evaluate: nothing to compile for).
    evaluator = BackgroundCompiled(evaluator, (ts.policy_params, ts.normalizer),
                                   jax.random.PRNGKey(0))

  def evaluate(ts, wall):
    if evaluator is None:
      return None, {"grid_success": float("nan"), "grid_success_min": float("nan")}
    res = jax.tree.map(np.asarray, evaluator((ts.policy_params, ts.normalizer),
                                             jax.random.PRNGKey(int(ts.env_steps))))
    succ = float(res["success_rate"].mean())
    by_type = res["success_rate"].reshape(max(len(openings), 1), -1).mean(1)
    by_handle = res["handle_success_rate"].mean(0) if per_handle else np.zeros(0)
    row = {"env_steps": int(ts.env_steps), "wall_s": wall, "grid_success": succ,
           # Every opening type, and every handle type, must reach a stopping target.
           "grid_success_min": float(np.concatenate([by_type, by_handle]).min()),
           **{k: float(v) for k, v in zip(per_type, by_type)},
           **{k: float(v) for k, v in zip(per_handle, by_handle)},
           "grid_time_s": float(np.nanmean(res["mean_time_s"])) if np.isfinite(res["mean_time_s"]).any() else float("nan"),
           "grid_collision": float(res["collision_rate"].mean())}
    eval_log.append(row)
    if primary:
      (run_dir / "eval_grid.json").write_text(json.dumps(
          {k: v.tolist() for k, v in res.items()} | {"env_steps": int(ts.env_steps)}, indent=1))
    if writer:
      writer.add_scalar("eval/grid_success", succ, int(ts.env_steps))
      for k in (*per_type, *per_handle):
        writer.add_scalar(f"eval/{k}", row[k], int(ts.env_steps))
      writer.flush()
    return res, row

  # Logged wall-clock includes building, compiling and prefilling, and goes on from where the
  # resumed checkpoint's row left it.
  wall_offset = metrics_log.last("wall_s") if resume_step is not None else 0.0
  per_chunk = tc.num_envs * tc.iterations_per_chunk
  bar = tqdm(total=tc.total_env_steps, initial=int(ts.env_steps), unit="step", unit_scale=True,
             disable=not (progress and primary), dynamic_ncols=True, desc=cfg.name)

  def on_chunk(row):
    metrics_log.append(row)
    if writer:
      for k, v in row.items():
        if k != "env_steps" and np.isfinite(v):
          writer.add_scalar(f"train/{k}", v, row["env_steps"])
      writer.flush()  # a kill keeps every row logged so far, as metrics.csv does
    bar.update(per_chunk)
    bar.set_postfix(success=f"{row['success_rate']:.2f}", sps=f"{row['env_steps_per_s']:,.0f}")

  def evaluate_and_report(ts, wall):
    res, erow = evaluate(ts, wall)
    if primary:
      types = "".join(f", {k[8:]} {erow[k]:.2f}" for k in (*per_type, *per_handle))
      bar.write(f"[{int(ts.env_steps):,} steps, {wall:.0f} s] grid success "
                f"{erow['grid_success']:.2f}{types}")
    return res, erow

  try:
    ts, outcome = loop.run(trainer.run_chunk, ts, loop.Schedule.of(tc, max_chunks),
                           started=t_start, wall_offset=wall_offset, on_chunk=on_chunk,
                           evaluate=evaluate_and_report if evaluator is not None else None,
                           checkpoint=ckpt.save)
  finally:
    bar.close()
  t0 = t_start - wall_offset
  reached = outcome.reached
  finished = (int(ts.env_steps) >= tc.total_env_steps or outcome.out_of_time
              or reached is not None)
  result = {"env_steps": int(ts.env_steps), "grad_steps": int(ts.grad_steps),
            "wall_s": time.perf_counter() - t0, "finished": finished, "last": outcome.last}
  if reached is not None:
    result["target_reached"] = {"env_steps": reached["env_steps"], "wall_s": reached["wall_s"],
                                "grid_success": reached["grid_success"]}
    if primary:
      (run_dir / "target_reached.json").write_text(json.dumps(result["target_reached"],
                                                              indent=1))
  if finished:
    res, erow = outcome.latest_eval
    if erow is None or erow["env_steps"] != int(ts.env_steps):  # not evaluated at this step yet
      res, erow = evaluate(ts, time.perf_counter() - t0)
    if res is not None:
      result["grid"] = _format_grids(res, openings, tc)
    result["grid_success"] = erow["grid_success"]
    result["grid_success_by_type"] = {k[8:]: erow[k] for k in per_type}
    if ckpt.latest_step() != int(ts.env_steps):
      ckpt.save(int(ts.env_steps), ts)
    if primary:
      plots.plot_curves(run_dir / "metrics.csv", run_dir / "curves.png", run_dir / "eval.csv",
                        title=cfg.name)
      if openings and hasattr(env, "reset_to"):  # a door environment: the robot's policy
        result["policy"] = str(export.write_run_policy(run_dir, ts.policy_params, ts.normalizer,
                                                       cfg, env.config, int(ts.env_steps)))
  elif outcome.chunks and (ckpt.latest_step() or 0) < int(ts.env_steps) and max_chunks is None:
    ckpt.save(int(ts.env_steps), ts)
  ckpt.close()
  if writer:
    writer.close()
  if isinstance(evaluator, BackgroundCompiled):
    evaluator.wait()  # no compilation left running behind the caller
  result["state"] = ts
  result["trainer"] = trainer
  return result


def export_checkpoint(run_dir, step: int | None = None, out=None) -> pathlib.Path:
  """``mjxdoor export RUN_DIR``: the policy of a run's checkpoint at ``step`` (default: the
  latest) as ``out`` (default RUN_DIR/policy.npz). Reads only the policy parameters and
  observation statistics (no environment is stepped, no buffer is loaded)."""
  run_dir = pathlib.Path(run_dir)
  if not (run_dir / "config.toml").exists():
    raise ValueError(f"{run_dir} is not a run directory (no config.toml)")
  cfg = exp.load(str(run_dir / "config.toml"))
  directory = (run_dir / "checkpoints").resolve()
  if not directory.is_dir():  # checked first: orbax would create the directory
    raise ValueError(f"no checkpoint in {run_dir}: it has no checkpoints/ directory")
  env = cfg.make_env()
  if not _eval_openings(env):
    raise ValueError(f"{run_dir} trained {cfg.env!r}, not a door environment: no policy for "
                     "the robot")
  trainer = Trainer(env, cfg.sac, cfg.train)
  with quiet_orbax():
    mgr = ocp.CheckpointManager(directory, options=ocp.CheckpointManagerOptions(create=False,
                                                                               read_only=True))
    steps = list(mgr.all_steps())
    if not steps:
      raise ValueError(f"no checkpoint in {directory}")
    step = max(steps) if step is None else step
    if step not in steps:
      raise ValueError(f"no checkpoint {step} in {run_dir}; available: {sorted(steps)}")
    try:
      saved = mgr.restore(step, args=ocp.args.StandardRestore())
    except Exception as e:
      raise ValueError(f"checkpoint {step} in {run_dir} could not be read "
                       f"({first_line(e)}); export another step with --checkpoint "
                       f"(available: {sorted(steps)})") from None
  # Policy and normaliser come before the environment state among the saved leaves.
  template = trainer.learner_state(jax.random.PRNGKey(0))
  leaves, treedef = jax.tree.flatten(template)
  restored = jax.tree.unflatten(treedef, [saved.get(f"{i:05d}", x) for i, x in enumerate(leaves)])
  return export.write_run_policy(run_dir, restored.policy_params, restored.normalizer, cfg,
                                 env.config, int(step), out)
