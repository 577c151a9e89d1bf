"""``mjxdoor throughput``'s bookkeeping: the backends it compares and their ratios (the speed
itself is a benchmark, docs/BENCHMARKS.md)."""
import pytest

from mjxdoor import throughput


def _result(impl, num_envs, rate):
  return throughput.ThroughputResult(
      env="door_push_ccw", num_envs=num_envs, steps=10, substeps=15, compile_s=1.0, run_s=1.0,
      control_steps_per_s=rate, physics_steps_per_s=15 * rate, device="cpu",
      episodes_finished=0, impl=impl)


def test_each_backend_is_reported_against_jax_at_the_same_batch_size():
  results = [_result("jax", 1024, 36_000.0), _result("warp", 1024, 27_000.0),
             _result("jax", 4096, 70_000.0), _result("warp", 4096, 98_000.0),
             _result("warp", 16384, 400_000.0)]  # no jax run at 16,384: no ratio
  assert throughput.ratios(results) == ["1024 worlds: warp/jax 0.75", "4096 worlds: warp/jax 1.40"]
  assert "(warp)" in results[1].summary()


def test_an_unknown_backend_is_refused_before_anything_is_built():
  with pytest.raises(ValueError, match="physics.impl 'cuda'.*jax.*warp"):
    throughput.measure("door_push_ccw", num_envs=1, steps=1, impl="cuda")
