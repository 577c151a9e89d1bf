"""Compile a jitted function in a background thread, so its compilation overlaps the main
program's.

A training run compiles two large programs that both contain the environment step: the
training chunk and the grid evaluator. Compiled one after the other, the evaluator's
compilation adds to the time before the first evaluation — most of the wall clock of a short
GPU run. XLA compiles outside the GIL, so the two compile side by side.
"""
from __future__ import annotations

import threading

import jax


def _spec(x):
  sharding = getattr(x, "sharding", None)
  return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)


class BackgroundCompiled:
  """``fn`` (jitted) lowered for arguments shaped like ``example_args`` and compiled in a
  thread started now. Calling it waits for that compilation; should it have failed, or the
  arguments no longer match it, the call goes through ``fn`` itself (which compiles in the
  caller, and reports any real error there)."""

  def __init__(self, fn, *example_args):
    self._fn = fn
    self._compiled = None
    specs = jax.tree.map(_spec, example_args)  # shapes only: the arrays may be donated later
    self._thread = threading.Thread(target=self._compile, args=specs, daemon=True,
                                    name="background-compile")
    self._thread.start()

  def _compile(self, *specs):
    try:
      self._compiled = self._fn.lower(*specs).compile()
    except Exception:  # pylint: disable=broad-except  (the caller's path reports it)
      self._compiled = None

  @property
  def ready(self) -> bool:
    """Whether the background compilation has finished (successfully or not)."""
    return not self._thread.is_alive()

  def wait(self) -> None:
    self._thread.join()

  def __call__(self, *args):
    self._thread.join()
    if self._compiled is not None:
      try:
        return self._compiled(*args)
      except (TypeError, ValueError):  # e.g. an argument laid out differently than expected
        self._compiled = None
    return self._fn(*args)
