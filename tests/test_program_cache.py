"""Traced programs kept on disk (``mjxdoor.program_cache``): a second run loads instead of
tracing, gets the same results, and never a program traced for another closure or code."""
import threading
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.sac.train import Trainer
from envs.probes import ProbeEnv
from mjxdoor import program_cache
from tests.test_sac import SMALL_SAC, SMALL_TRAIN

SCALE = 3.0  # a module-level constant a traced function reads (tests' code is not fingerprinted)


@pytest.fixture
def folder(tmp_path, monkeypatch):
  monkeypatch.setenv("MJXDOOR_PROGRAM_CACHE", str(tmp_path / "programs"))
  return tmp_path / "programs"


def _counting(offset):
  traces = []

  def fn(tree, x, *, factor=2.0):
    traces.append(1)  # runs once per trace, never when the program is loaded
    return {"sum": tree["a"] * SCALE + x + offset, "pair": (tree["b"], x * factor)}

  return fn, traces


def _args():
  return {"a": jnp.arange(3.0), "b": jnp.ones((2, 2), jnp.int32)}, jnp.float32(0.5)


def test_a_second_program_loads_from_disk_instead_of_tracing_and_agrees(folder):
  offset = np.float32(1.0)
  fn, traces = _counting(offset)
  first = program_cache.jit(fn)
  expected = first(*_args())
  assert (first.traced, first.loaded, len(traces)) == (1, 0, 1)
  assert len(list(folder.glob("*" + program_cache.SUFFIX))) == 1
  fn2, traces2 = _counting(np.float32(1.0))  # a new closure of equal value: the same program
  second = program_cache.jit(fn2)
  got = second(*_args())
  assert (second.traced, second.loaded, len(traces2)) == (0, 1, 0)
  assert jax.tree.structure(got) == jax.tree.structure(expected)
  for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(expected)):
    np.testing.assert_array_equal(a, b)
  np.testing.assert_allclose(got["sum"], np.arange(3.0) * SCALE + 1.5)
  # Keyword arguments are traced like positional ones: a new one is a new signature.
  assert second(*_args(), factor=1.0)["pair"][1] == 0.5 and second.traced == 1
  assert second(*_args(), factor=3.0)["pair"][1] == 1.5 and second.traced == 1


def test_the_key_holds_the_closure_the_module_constants_and_the_argument_shapes(folder,
                                                                                  monkeypatch):
  fn, _ = _counting(np.float32(1.0))
  base = program_cache.jit(fn).key(*_args())
  other_offset, _ = _counting(np.float32(2.0))
  assert program_cache.jit(other_offset).key(*_args()) != base
  tree, x = _args()
  assert program_cache.jit(fn).key({**tree, "a": jnp.arange(4.0)}, x) != base
  assert program_cache.jit(fn).key(tree, x.astype(jnp.float16)) != base
  assert program_cache.jit(fn, donate_argnums=0).key(*_args()) != base
  monkeypatch.setattr(f"{__name__}.SCALE", 4.0)
  assert program_cache.jit(fn).key(*_args()) != base
  monkeypatch.undo()
  assert program_cache.jit(fn).key(*_args()) == base


def test_a_closure_with_no_value_to_name_is_compiled_uncached(folder):
  lock = threading.Lock()

  def fn(x):
    with lock:  # a lock has no description by value: the program cannot be keyed
      return x + 1

  program = program_cache.jit(fn)
  assert not program.cached
  np.testing.assert_array_equal(program(jnp.arange(3)), [1, 2, 3])
  assert not folder.exists() or not list(folder.iterdir())
  with pytest.raises(program_cache.Unnameable, match="lock"):
    program_cache.closure_digest(fn)


def test_a_damaged_program_file_is_named_removed_and_traced_again(folder):
  fn, traces = _counting(np.float32(1.0))
  expected = program_cache.jit(fn)(*_args())
  (path,) = folder.glob("*" + program_cache.SUFFIX)
  path.write_bytes(b"not a program")
  fn, traces = _counting(np.float32(1.0))  # as a new process would build it (no traces yet)
  again = program_cache.jit(fn)
  with pytest.warns(UserWarning, match="unreadable"):
    got = again(*_args())
  assert (again.traced, again.loaded) == (1, 0)
  np.testing.assert_array_equal(got["sum"], expected["sum"])
  fn, _ = _counting(np.float32(1.0))
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    reread = program_cache.jit(fn)
    assert reread(*_args())["pair"][1] == 1.0 and reread.loaded == 1  # the rewritten file


def test_off_means_plain_jit(monkeypatch):
  monkeypatch.setenv("MJXDOOR_PROGRAM_CACHE", "off")
  fn, traces = _counting(np.float32(0.0))
  program = program_cache.jit(fn)
  assert not program.cached
  program(*_args())
  program(*_args())
  assert len(traces) == 1 and program.programs == 1


def test_a_trainer_loaded_from_disk_runs_the_same_chunk_as_the_one_that_traced_it(folder):
  """The training chunk (shard_map over the mesh, the state donated) loaded by a second
  trainer gives the first trainer's numbers exactly."""
  results = []
  for _ in range(2):
    trainer = Trainer(ProbeEnv("obs_reward"), SMALL_SAC, SMALL_TRAIN)
    ts = trainer.init(jax.random.PRNGKey(7))
    for _ in range(2):
      ts, stats = trainer.run_chunk(ts)
    results.append((trainer._chunk.traced, trainer._chunk.loaded,  # pylint: disable=protected-access
                    jax.tree.map(np.asarray, (ts.q_params, stats))))
  assert results[0][:2] == (1, 0) and results[1][:2] == (0, 1)
  for a, b in zip(jax.tree.leaves(results[0][2]), jax.tree.leaves(results[1][2])):
    np.testing.assert_array_equal(a, b)


def test_a_trainers_programs_are_keyed_on_its_layout_not_on_its_schedule(folder):
  import dataclasses
  key = lambda train: program_cache.closure_digest(
      Trainer(ProbeEnv("constant"), SMALL_SAC, train)._iteration)  # pylint: disable=protected-access
  base = key(SMALL_TRAIN)
  for schedule in ({"eval_every": 7}, {"max_wall_s": 9.0}, {"seed": 3}, {"checkpoint_every": 5}):
    assert key(dataclasses.replace(SMALL_TRAIN, **schedule)) == base, schedule
  for layout in ({"num_envs": 32}, {"updates_per_batch": 2}, {"min_replay": 128},
                 {"iterations_per_chunk": 10}, {"replay_capacity": 8192}):
    assert key(dataclasses.replace(SMALL_TRAIN, **layout)) != base, layout
  assert program_cache.closure_digest(Trainer(
      ProbeEnv("constant"), dataclasses.replace(SMALL_SAC, tau=0.01), SMALL_TRAIN)._iteration) != base  # pylint: disable=protected-access


def test_past_its_bound_the_folder_drops_the_least_recently_used_programs(tmp_path):
  import os
  for i, name in enumerate(("old", "used", "new")):
    path = tmp_path / f"{name}{program_cache.SUFFIX}"
    path.write_bytes(b"x" * 100)
    os.utime(path, (1000 + i, 1000 + i))
  os.utime(tmp_path / f"used{program_cache.SUFFIX}", (2000, 2000))  # loaded since
  program_cache._prune(tmp_path, limit=250)  # pylint: disable=protected-access
  assert sorted(p.stem for p in tmp_path.iterdir()) == ["new", "used"]


def test_every_program_a_training_run_compiles_is_kept(folder):
  """The chunk, the batched reset and the grid evaluator of a run on a real door all have a
  description by value (building them traces nothing): none silently falls back to tracing
  on every run."""
  import envs
  from agents.evaluate import make_grid_evaluator
  from agents.sac.runner import evaluation_policy
  env = envs.make("door_push_ccw")
  trainer = Trainer(env, SMALL_SAC, SMALL_TRAIN)
  assert program_cache.jit(trainer.batched_env.reset).cached
  assert program_cache.jit(trainer._iteration).cached  # pylint: disable=protected-access
  assert make_grid_evaluator(env, evaluation_policy(trainer)).cached
  # The benchmarks' evaluator of an exported file: its weights are the closure.
  from mjxdoor.benchmark.sim2sim import jax_act
  from mjxdoor.onboard.policy import Policy
  assert make_grid_evaluator(env, jax_act(Policy.load("artifacts/door_push_ccw.npz"))).cached
