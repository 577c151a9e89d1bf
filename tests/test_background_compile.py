"""The evaluator's compilation in a background thread: same results, compiled once, and a
fall-back through the jitted function when the arguments do not match."""
import jax
import jax.numpy as jnp
import numpy as np

from agents.background_compile import BackgroundCompiled


def _counted():
  traces = []

  @jax.jit
  def f(params, key):
    traces.append(1)
    return params["w"] @ params["x"] + jax.random.normal(key, ())

  return f, traces


def test_background_compiled_matches_and_traces_once():
  f, traces = _counted()
  params = {"w": jnp.ones((3, 4)), "x": jnp.arange(4.0)}
  fast = BackgroundCompiled(f, params, jax.random.PRNGKey(0))
  fast.wait()
  assert fast.ready and len(traces) == 1  # lowered in the thread, before any call
  key = jax.random.PRNGKey(7)
  np.testing.assert_allclose(fast(params, key), 6.0 + jax.random.normal(key, ()), rtol=1e-6)
  fast(params, jax.random.PRNGKey(8))
  assert len(traces) == 1 and fast._compiled is not None  # pylint: disable=protected-access


def test_background_compiled_survives_donated_examples_and_falls_back():
  f, traces = _counted()
  params = {"w": jnp.ones((3, 4)), "x": jnp.arange(4.0)}
  fast = BackgroundCompiled(f, params, jax.random.PRNGKey(0))
  params["w"].delete()  # the example arrays may be donated before the thread lowers them
  fresh = {"w": jnp.full((3, 4), 2.0), "x": jnp.arange(4.0)}
  key = jax.random.PRNGKey(1)
  np.testing.assert_allclose(fast(fresh, key), 2.0 * 6.0 + jax.random.normal(key, ()), rtol=1e-6)
  # Other shapes than the example's: served by the jitted function, not an error.
  other = {"w": jnp.ones((2, 5)), "x": jnp.ones(5)}
  np.testing.assert_allclose(fast(other, key), np.full(2, 5.0) + jax.random.normal(key, ()),
                             rtol=1e-6)
