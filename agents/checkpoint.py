"""Orbax checkpoints of the complete training state, written atomically.

Orbax writes each step into a temporary directory and renames it when complete, so a run
killed at any moment (SIGKILL included) leaves every earlier checkpoint intact.
"""
from __future__ import annotations

import pathlib

import jax
import orbax.checkpoint as ocp


class Checkpointer:
  def __init__(self, directory, max_to_keep: int = 3, with_buffer: bool = True):
    self.directory = pathlib.Path(directory).resolve()
    self.with_buffer = with_buffer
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
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, self._saved(template))
    try:
      restored = self._mgr.restore(step, args=ocp.args.StandardRestore(abstract))
    except Exception as e:  # orbax raises many kinds; name the file and the cause
      raise ValueError(f"checkpoint {self.directory / str(step)} could not be restored "
                       f"(corrupted, or from a different configuration): {e}") from e
    return self._unflatten(template, restored), step

  def close(self):
    self._mgr.close()


def saved_leaves(directory, step: int | None = None) -> tuple[dict, int]:
  """Every array a ``Checkpointer`` saved in ``directory`` at ``step`` (default: the
  latest), by flat index, without a template: for taking part of another run's state."""
  directory = pathlib.Path(directory).resolve()
  if not directory.is_dir():
    raise FileNotFoundError(f"no checkpoints directory {directory}")
  mgr = ocp.CheckpointManager(directory, item_handlers=ocp.StandardCheckpointHandler())
  try:
    step = mgr.latest_step() if step is None else step
    if step is None:
      raise FileNotFoundError(f"no checkpoint in {directory}")
    try:
      meta = mgr.item_metadata(step)
      abstract = {k: jax.ShapeDtypeStruct(v.shape, v.dtype) for k, v in meta.items()}
      return dict(mgr.restore(step, args=ocp.args.StandardRestore(abstract))), step
    except Exception as e:  # orbax raises many kinds; name the file and the cause
      raise ValueError(f"checkpoint {directory / str(step)} could not be read "
                       f"(corrupted?): {e}") from e
  finally:
    mgr.close()
