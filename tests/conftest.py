"""Test setup: XLA flags before JAX starts, a persistent compile cache, and the workers.

The suite is dominated by compiling MJX programs (docs/TESTING.md). Two things keep it
inside its budget without changing what a test proves:
- LLVM at optimisation level 0 (``TEST_XLA_FLAGS``): MJX's reset and step compile about
  half as long on the CPU as at XLA's default level; they then run about 4× slower, which
  costs a test of a few dozen steps far less than it saves (docs/TESTING.md has both
  measurements). Tests only: training, benchmarks and the robot keep XLA's defaults.
- pytest-xdist workers (``-n auto --dist loadgroup`` in pyproject.toml), at most
  ``MAX_WORKERS``: XLA compiles a program on one core, so two workers compile two programs at
  once. The tests of a module that share a module fixture (a built environment and its
  compiled programs) run on one worker, so that it is compiled once
  (``pytest_collection_modifyitems``).
"""
import os

TEST_XLA_FLAGS = "--xla_backend_optimization_level=0"
MAX_WORKERS = 4
"""More workers each hold their own compiled programs (1–3 GiB each) for little gain."""

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
  os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()

import mjxdoor  # noqa: E402,F401  (must precede any jax import: it adds the CPU flag)

import jax  # noqa: E402

jax.config.update("jax_platforms", "cpu")
_cache = os.environ.get("JAX_COMPILATION_CACHE_DIR",
                        os.path.join(os.path.expanduser("~"), ".cache", "mjxdoor", "jax"))
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_xdist_auto_num_workers(config):  # pylint: disable=unused-argument
  """``-n auto``: one worker per core, at most ``MAX_WORKERS``."""
  return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


def pytest_collection_modifyitems(config, items):  # pylint: disable=unused-argument
  """Group the tests that share a module-scoped fixture onto one xdist worker: each worker
  would otherwise build and compile the fixture's programs itself."""
  import pytest
  for item in items:
    info = getattr(item, "_fixtureinfo", None)
    shared = [name for name, defs in (info.name2fixturedefs.items() if info else ())
              if defs and defs[-1].scope == "module"]
    if shared:
      item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}:module-fixtures"))
