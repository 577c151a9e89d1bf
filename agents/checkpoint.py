"""Orbax checkpoints of the complete training state, written atomically.

Orbax writes each step into a temporary directory and renames it when complete, so a run
killed at any moment (SIGKILL included) leaves every earlier checkpoint intact.
"""
from __future__ import annotations

import contextlib
import datetime
import logging
import pathlib
import shutil

import jax
import orbax.checkpoint as ocp

SET_ASIDE = "set_aside"
"""Folder of a run directory that receives checkpoints newer than the step a run resumed from
(``Checkpointer.set_aside_after``): the continuing run would write those steps again."""


def first_line(e: Exception) -> str:
  """The first line of an exception's message: orbax and TensorStore add dozens more."""
  text = str(e).strip()
  return text.splitlines()[0] if text else type(e).__name__


@contextlib.contextmanager
def quiet_orbax():
  """Keep orbax's absl log lines (``ERROR:absl:`` about a damaged checkpoint it skips) out of
  a command's output: the command reports what matters itself."""
  logger = logging.getLogger("absl")
  level = logger.level
  logger.setLevel(logging.CRITICAL)
  try:
    yield
  finally:
    logger.setLevel(level)


class Checkpointer:
  def __init__(self, directory, max_to_keep: int = 3, with_buffer: bool = True):
    self.directory = pathlib.Path(directory).resolve()
    self.with_buffer = with_buffer
    with quiet_orbax():
      self._mgr = ocp.CheckpointManager(
          self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep,
                                                               create=True))

  def _saved(self, state) -> dict:
    """The state's non-empty leaves by flat index (orbax refuses zero-size arrays, which
    mjx.Data has), without the replay buffer unless asked for."""
    state = state if self.with_buffer else state.replace(buffer=None)
    leaves = jax.tree.leaves(state)
    return {f"{i:05d}": x for i, x in enumerate(leaves) if getattr(x, "size", 1) > 0}

  def _unflatten(self, template, saved: dict):
    core = template if self.with_buffer else template.replace(buffer=None)
    leaves, treedef = jax.tree.flatten(core)
    leaves = [saved.get(f"{i:05d}", x) for i, x in enumerate(leaves)]
    restored = jax.tree.unflatten(treedef, leaves)
    return restored if self.with_buffer else restored.replace(buffer=template.buffer)

  def latest_step(self) -> int | None:
    return self._mgr.latest_step()

  def all_steps(self) -> list[int]:
    return list(self._mgr.all_steps())

  def save(self, step: int, state) -> None:
    self._mgr.save(int(step), args=ocp.args.StandardSave(self._saved(state)))
    self._mgr.wait_until_finished()

  def restore(self, template, step: int | None = None):
    """Restore into the shapes, dtypes and shardings of ``template`` (a fresh state)."""
    step = self.latest_step() if step is None else step
    if step is None:
      raise FileNotFoundError(f"no checkpoint in {self.directory}")
    if step not in self.all_steps():
      raise ValueError(f"no checkpoint {step} in {self.directory}; available: "
                       f"{sorted(self.all_steps())}")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, self._saved(template))
    try:
      with quiet_orbax():
        restored = self._mgr.restore(step, args=ocp.args.StandardRestore(abstract))
    except Exception as e:  # orbax raises many kinds; name the file, the cause, the way on
      older = sorted(s for s in self.all_steps() if s < step)
      way = (f"; resume from an older one with --from-checkpoint STEP (available: {older}; "
             f"the newer ones are moved to {self.directory.parent / SET_ASIDE}/, nothing is "
             "deleted)" if older else "; no older checkpoint to resume from")
      raise ValueError(f"checkpoint {self.directory / str(step)} could not be restored "
                       f"(damaged, or from a different configuration: {first_line(e)})"
                       f"{way}") from None
    return self._unflatten(template, restored), step

  def set_aside_after(self, step: int) -> pathlib.Path | None:
    """Move every checkpoint newer than ``step`` out of the way of a run resumed from it, to
    ``RUN_DIR/set_aside/checkpoints-<time>/``; the folder, or None when there was none."""
    newer = sorted(s for s in self.all_steps() if s > step)
    if not newer:
      return None
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S")
    target = self.directory.parent / SET_ASIDE / f"checkpoints-{stamp}"
    target.mkdir(parents=True)
    for s in newer:
      shutil.move(str(self.directory / str(s)), str(target / str(s)))
    with quiet_orbax():
      self._mgr.reload()
    return target

  def close(self):
    self._mgr.close()


def saved_leaves(directory, step: int | None = None) -> tuple[dict, int]:
  """Every array a ``Checkpointer`` saved in ``directory`` at ``step`` (default: the
  latest), by flat index, without a template: for taking part of another run's state."""
  directory = pathlib.Path(directory).resolve()
  if not directory.is_dir():
    raise FileNotFoundError(f"no checkpoints directory {directory}")
  with quiet_orbax():
    mgr = ocp.CheckpointManager(directory, item_handlers=ocp.StandardCheckpointHandler())
  try:
    step = mgr.latest_step() if step is None else step
    if step is None:
      raise FileNotFoundError(f"no checkpoint in {directory}")
    try:
      meta = mgr.item_metadata(step)
      abstract = {k: jax.ShapeDtypeStruct(v.shape, v.dtype) for k, v in meta.items()}
      with quiet_orbax():
        return dict(mgr.restore(step, args=ocp.args.StandardRestore(abstract))), step
    except Exception as e:  # orbax raises many kinds; name the file and the cause
      raise ValueError(f"checkpoint {directory / str(step)} could not be read "
                       f"(damaged? {first_line(e)})") from None
  finally:
    mgr.close()
