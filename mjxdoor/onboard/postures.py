"""The hand-over postures file: what APF's ST1–ST3 hand over to an RL ST4, recorded per door
by ``mjxdoor.sim.handover`` and read by the training environment (``DoorEnvConfig.
doors.start_postures``). Numpy alone, like the rest of ``mjxdoor.onboard``.

The file (``npzfile`` style, checksummed): ``q`` (N, 7) rad, ``opening`` / ``handle`` (N,)
indices into ``OPENINGS`` / ``HANDLES``, ``width`` (N,) m, ``seed`` (N,), ``door_angle`` (N,)
rad, and a JSON ``metadata`` (format, schema version, what produced it).
"""
from __future__ import annotations

import pathlib

import numpy as np

from mjxdoor.onboard import npzfile

FORMAT = "mjxdoor-handover-postures"
SCHEMA_VERSION = 1
OPENINGS = ("push_ccw", "push_cw", "pull_ccw", "pull_cw")
HANDLES = ("lever", "knob", "bar")
ARRAYS = {"q": (None, 7), "opening": (None,), "handle": (None,), "width": (None,),
          "seed": (None,), "door_angle": (None,)}


class HandoverFileError(ValueError):
  """A hand-over postures file that is missing, malformed, or not of this format."""


def resolve(path) -> pathlib.Path:
  """``path`` as given if it exists, else relative to the repository (as experiment files
  name ``artifacts/handover_postures.npz``)."""
  p = pathlib.Path(path)
  if p.exists() or p.is_absolute():
    return p
  return pathlib.Path(__file__).resolve().parents[2] / p


def write(path, arrays: dict, provenance: dict) -> pathlib.Path:
  arrays = {k: np.asarray(arrays[k], np.float64 if k in ("q", "width", "door_angle")
                          else np.int64) for k in ARRAYS}
  meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "openings": OPENINGS,
          "handles": HANDLES, **provenance}
  return npzfile.write(path, meta, arrays)  # a file already there stays whole until replaced


def load(path) -> dict:
  """The arrays of a hand-over file, checked: format, checksum, shapes, finite, indices in range."""
  arrays, _ = npzfile.read(path, FORMAT, SCHEMA_VERSION, HandoverFileError, "hand-over postures")
  n = None
  for k, shape in ARRAYS.items():
    if k not in arrays:
      raise HandoverFileError(f"{path}: missing array {k!r}")
    a = arrays[k]
    n = a.shape[0] if n is None else n
    if a.shape != (n,) + shape[1:] or not np.all(np.isfinite(a)):
      raise HandoverFileError(f"{path}: array {k!r} has shape {a.shape} or non-finite values "
                              f"(expected ({n},) + {shape[1:]}, finite)")
  if n == 0:
    raise HandoverFileError(f"{path}: no postures")
  for k, names in (("opening", OPENINGS), ("handle", HANDLES)):
    if arrays[k].min() < 0 or arrays[k].max() >= len(names):
      raise HandoverFileError(f"{path}: {k} index outside 0..{len(names) - 1}")
  return arrays
