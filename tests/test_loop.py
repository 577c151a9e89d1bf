"""The training loop's schedule (``agents.sac.loop``), driven by a stand-in trainer: no JAX
program, no files."""
import dataclasses

import numpy as np
import pytest

from agents.sac import loop


@dataclasses.dataclass(frozen=True)
class _State:
  env_steps: int = 0
  grad_steps: int = 0


def _chunk(steps: int = 50, grads: int = 5):
  stats = {"episodes": np.array([1, 1]), "successes": np.array([1, 0]),
           "time_to_open_sum": np.array([2.0, 0.0]), "collisions": np.array([0, 1]),
           "nonfinite": np.array([0, 0]), "reward": np.array([0.5, 1.5]),
           "alpha": np.array([0.0, 0.2]), "critic_loss": np.array([9.0, 3.0])}
  return lambda ts: (_State(ts.env_steps + steps, ts.grad_steps + grads), stats)


class _Clock:
  def __init__(self, tick: float = 1.0):
    self.t, self.tick = 0.0, tick

  def __call__(self):
    self.t += self.tick
    return self.t


def test_evaluates_and_checkpoints_on_their_cadence_and_stops_at_the_target():
  rows, evals, saved = [], [], []
  grids = iter([0.5, 0.9, 0.99, 1.0])

  def evaluate(ts, wall):
    evals.append(ts.env_steps)
    return "res", {"grid_success_min": next(grids), "env_steps": ts.env_steps}

  schedule = loop.Schedule(total_env_steps=10_000, eval_every=100, checkpoint_every=200,
                           stop_at_success=0.97)
  ts, out = loop.run(_chunk(), _State(), schedule, started=0.0, on_chunk=rows.append,
                     evaluate=evaluate, checkpoint=lambda step, ts: saved.append(step),
                     clock=_Clock())
  assert evals == [100, 200, 300]  # every 100 steps, stopped by the third
  assert saved == [200]
  assert out.reached == {"grid_success_min": 0.99, "env_steps": 300}
  assert ts.env_steps == 300 and out.chunks == 6 and [r["env_steps"] for r in rows] == list(
      range(50, 301, 50))
  assert out.latest_eval[0] == "res" and not out.out_of_time


def test_a_chunks_row_counts_episodes_and_only_the_iterations_that_learned():
  rows = []
  loop.run(_chunk(), _State(), loop.Schedule(total_env_steps=50), started=0.0,
           on_chunk=rows.append, clock=_Clock(tick=0.5))
  row = rows[0]
  assert row["episodes"] == 2 and row["success_rate"] == 0.5 and row["collision_rate"] == 0.5
  assert row["time_to_open"] == 2.0 and row["reward"] == 1.0
  assert row["critic_loss"] == 3.0  # the warm-up iteration (α = 0) is left out
  assert row["env_steps_per_s"] == pytest.approx(50 / 0.5) and row["grad_steps_per_s"] == 10


def test_stops_on_the_wall_clock_budget_the_step_budget_and_max_chunks():
  clock = _Clock(tick=10.0)
  ts, out = loop.run(_chunk(), _State(), loop.Schedule(total_env_steps=10_000, max_wall_s=35.0),
                     started=0.0, clock=clock)
  assert out.out_of_time and out.chunks < 10
  ts, out = loop.run(_chunk(), _State(), loop.Schedule(total_env_steps=120), started=0.0,
                     clock=_Clock())
  assert ts.env_steps == 150 and out.chunks == 3 and not out.out_of_time
  _, out = loop.run(_chunk(), _State(), loop.Schedule(total_env_steps=10_000, max_chunks=2),
                    started=0.0, clock=_Clock())
  assert out.chunks == 2 and out.reached is None


def test_a_resumed_run_goes_on_with_its_cadence_and_its_wall_clock():
  rows, evals = [], []
  evaluate = lambda ts, wall: (evals.append((ts.env_steps, wall)) or
                               (None, {"grid_success_min": 0.0}))
  loop.run(_chunk(), _State(env_steps=150), loop.Schedule(total_env_steps=300, eval_every=100),
           started=0.0, wall_offset=40.0, on_chunk=rows.append, evaluate=evaluate,
           clock=_Clock())
  assert [e[0] for e in evals] == [200, 300]  # the next multiple, not 150 + 100
  assert rows[0]["wall_s"] == pytest.approx(40.0 + 2.0)  # the offset, then this run's clock
