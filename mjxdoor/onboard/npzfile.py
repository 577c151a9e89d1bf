"""The validated ``.npz`` container shared by the exported policy and segmentation files.

Both files are a flat set of named arrays plus a ``metadata`` JSON string carrying the
format name, the schema version and a SHA-256 checksum over the arrays (``docs/EXPORT.md``).
``read`` checks those three and hands back the arrays and the metadata; each file type then
checks its own contents. numpy only: it runs on the robot.
"""
from __future__ import annotations

import hashlib
import json
import zipfile

import numpy as np


def checksum(arrays: dict) -> str:
  """sha256 over the arrays in name order: name, dtype, shape, then the C-order bytes."""
  h = hashlib.sha256()
  for name in sorted(arrays):
    a = np.ascontiguousarray(arrays[name])
    h.update(name.encode())
    h.update(str(a.dtype).encode())
    h.update(str(a.shape).encode())
    h.update(a.tobytes())
  return h.hexdigest()


def read(path, fmt: str, schema_version: int | tuple[int, ...], error: type[Exception], what: str) -> tuple[dict, dict]:
  """(arrays, metadata) of a ``fmt`` file at ``path``, or ``error`` naming what is wrong:
  unreadable, no or malformed metadata, another format or schema version (``schema_version``:
  the one readable, or a tuple of them), a checksum that does not match the arrays. ``what`` names the file kind in the messages."""
  try:
    with np.load(path, allow_pickle=False) as f:
      arrays = {k: f[k] for k in f.files}
  except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
    raise error(f"{path}: not a readable {what} file ({e})") from None
  if "metadata" not in arrays:
    raise error(f"{path}: no 'metadata' record")
  try:
    meta = json.loads(str(arrays.pop("metadata")))
  except json.JSONDecodeError as e:
    raise error(f"{path}: metadata is not valid JSON ({e})") from None
  if not isinstance(meta, dict):
    raise error(f"{path}: metadata is not a JSON object")
  if meta.get("format") != fmt:
    raise error(f"{path}: format {meta.get('format')!r}, expected {fmt!r}")
  readable = schema_version if isinstance(schema_version, tuple) else (schema_version,)
  if meta.get("schema_version") not in readable:
    raise error(f"{path}: schema version {meta.get('schema_version')!r}; this runtime reads "
                f"version {' or '.join(map(str, readable))}")
  if meta.get("checksum") != checksum(arrays):
    raise error(f"{path}: checksum mismatch: the arrays were changed or damaged")
  return arrays, meta
