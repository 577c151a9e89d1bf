"""The persistent JAX compilation cache, on by default for the commands that compile.

A second run of the same experiment, benchmark or throughput measurement loads its XLA
programs from disk instead of compiling them again; ``mjxdoor.program_cache`` keeps the traced
programs beside them (in ``programs/``), so it does not trace them again either. The
directory is ``$JAX_COMPILATION_CACHE_DIR`` if set, else ``DEFAULT_DIR``; set the variable to
``off`` (or empty) to compile afresh.
"""
from __future__ import annotations

import os
import pathlib

DEFAULT_DIR = pathlib.Path.home() / ".cache" / "mjxdoor" / "jax"
MIN_COMPILE_TIME_S = 1.0
"""Programs that compile faster than this are not worth a file."""
OFF = ("", "off", "none", "0")


def directory() -> pathlib.Path | None:
  """Where compiled programs are kept; None when the cache is turned off."""
  value = os.environ.get("JAX_COMPILATION_CACHE_DIR")
  if value is None:
    return DEFAULT_DIR
  return None if value.strip().lower() in OFF else pathlib.Path(value)


def enable() -> pathlib.Path | None:
  """Point JAX's persistent cache at ``directory()`` (before the first compilation)."""
  path = directory()
  import jax  # pylint: disable=import-outside-toplevel
  if path is None:
    jax.config.update("jax_compilation_cache_dir", None)
    return None
  path.mkdir(parents=True, exist_ok=True)
  jax.config.update("jax_compilation_cache_dir", str(path))
  jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
  return path
