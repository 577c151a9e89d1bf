"""The training loop: compiled chunks, and when to evaluate, checkpoint and stop. Nothing else.

What a run does with its numbers (metrics files, TensorBoard, the progress bar, checkpoints
on disk) comes in as callbacks, the way Brax's trainers take a ``progress_fn``: the loop
itself writes nothing, so a test drives it with a stand-in trainer and no files.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class Schedule:
  """When the loop stops, evaluates and checkpoints (from ``TrainConfig``)."""
  total_env_steps: int
  eval_every: int = 0           # env steps between evaluations; 0: never
  checkpoint_every: int = 0     # env steps between checkpoints; 0: never
  stop_at_success: float = 0.0  # stop once an evaluation's ``grid_success_min`` reaches it; 0: never
  max_wall_s: float = 0.0       # wall-clock budget from ``started`` (compilation counts); 0: none
  max_chunks: int | None = None  # stop after this many chunks (tests, interruption experiments)

  @classmethod
  def of(cls, tc, max_chunks: int | None = None) -> "Schedule":
    return cls(tc.total_env_steps, tc.eval_every, tc.checkpoint_every, tc.stop_at_success,
               tc.max_wall_s, max_chunks)


@dataclasses.dataclass
class Outcome:
  """How a loop ended: the chunks it ran, the last chunk's row, the last evaluation's row,
  and the evaluation that reached ``stop_at_success`` (None if none did)."""
  chunks: int = 0
  last: dict = dataclasses.field(default_factory=dict)
  latest_eval: tuple[Any, dict | None] = (None, None)
  reached: dict | None = None
  out_of_time: bool = False


def _next_multiple(step: int, every: int) -> int | None:
  return (step // every + 1) * every if every else None


def run(run_chunk: Callable, ts, schedule: Schedule, *, started: float, wall_offset: float = 0.0,
        on_chunk: Callable[[dict], None] = lambda row: None,
        evaluate: Callable[[Any, float], tuple[Any, dict]] | None = None,
        checkpoint: Callable[[int, Any], None] = lambda step, ts: None,
        clock: Callable[[], float] = time.perf_counter):
  """Run ``run_chunk(ts) -> (ts, stats)`` until the schedule says stop; ``(ts, Outcome)``.

  ``started``: the ``clock()`` reading the wall-clock budget counts from; ``wall_offset``: the
  ``wall_s`` a resumed run goes on from. After every chunk ``on_chunk(row)`` gets its metrics
  row (``env_steps``, ``grad_steps``, ``wall_s``, the step rates and the chunk's stats,
  averaged); when due, ``evaluate(ts, wall_s) -> (result, row)`` (the row has
  ``grid_success_min``, which the stopping rule reads) and ``checkpoint(env_steps, ts)``.
  """
  out = Outcome()
  steps = int(ts.env_steps)
  next_eval = _next_multiple(steps, schedule.eval_every) if evaluate is not None else None
  next_ckpt = _next_multiple(steps, schedule.checkpoint_every)
  t0 = started - wall_offset
  steps0, grads0, t_prev = steps, int(ts.grad_steps), clock()

  def out_of_time() -> bool:
    return bool(schedule.max_wall_s) and clock() - started > schedule.max_wall_s

  while (int(ts.env_steps) < schedule.total_env_steps and out.reached is None
         and (schedule.max_chunks is None or out.chunks < schedule.max_chunks)
         and not out_of_time()):
    ts, stats = run_chunk(ts)
    out.chunks += 1
    now = clock()
    steps, grads = int(ts.env_steps), int(ts.grad_steps)
    row = {"env_steps": steps, "grad_steps": grads, "wall_s": now - t0,
           "env_steps_per_s": (steps - steps0) / max(now - t_prev, 1e-9),
           "grad_steps_per_s": (grads - grads0) / max(now - t_prev, 1e-9),
           **chunk_row(stats)}
    steps0, grads0, t_prev = steps, grads, now
    on_chunk(row)
    out.last = row
    if next_eval is not None and steps >= next_eval:
      out.latest_eval = evaluate(ts, now - t0)
      next_eval += schedule.eval_every
      # Every opening type (and handle type) must reach the target, not just their mean.
      if schedule.stop_at_success and out.latest_eval[1]["grid_success_min"] >= schedule.stop_at_success:
        out.reached = out.latest_eval[1]
    if next_ckpt is not None and steps >= next_ckpt:
      checkpoint(steps, ts)
      next_ckpt += schedule.checkpoint_every
  out.out_of_time = out_of_time()
  return ts, out


def chunk_row(stats: dict) -> dict:
  """One metrics row from a chunk's per-iteration stats (``Trainer.run_chunk``): episode
  outcomes over the episodes that ended in it, the reward terms' means, and the learner's
  metrics over the iterations that learned (α > 0: the random warm-up reports 0s)."""
  s = {k: np.asarray(v) for k, v in stats.items()}
  episodes = float(s["episodes"].sum())
  successes = float(s["successes"].sum())
  row = {"episodes": episodes,
         "success_rate": successes / episodes if episodes else float("nan"),
         "time_to_open": float(s["time_to_open_sum"].sum()) / successes if successes else float("nan"),
         "collision_rate": float(s["collisions"].sum()) / episodes if episodes else float("nan"),
         "nonfinite": float(s["nonfinite"].sum())}
  if "reward" in s:
    row["reward"] = float(s["reward"].mean())
  learned = s["alpha"] > 0 if "alpha" in s else None
  for k in ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean"):
    if k in s:
      row[k] = float(s[k][learned].mean()) if learned is not None and learned.any() else float("nan")
  for k in s:
    if k.startswith("reward/"):
      row[k] = float(s[k].mean())
  return row
