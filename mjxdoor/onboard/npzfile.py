"""The validated ``.npz`` container shared by the exported policy, segmentation and hand-over
files.

Each file is a flat set of named arrays plus a ``metadata`` JSON string carrying the format
name, the schema version and a SHA-256 checksum over the metadata and the arrays together
(``docs/EXPORT.md``, "The container"), so that neither can be changed alone. ``read`` checks
those and hands back the arrays and the metadata; each file type then checks its own
contents. ``resign`` brings a file of the older container, whose checksum covered the arrays
only, to this one. numpy only: it runs on the robot.
"""
from __future__ import annotations

import hashlib
import json
import pathlib
import zipfile

import numpy as np

COVERS = "metadata+arrays"
"""The value of ``metadata.checksum_covers`` in this container. Files without it were written
by mjxdoor before its checksum covered the metadata: ``read`` refuses them, ``resign``
converts them."""


def canonical_metadata(meta: dict) -> bytes:
  """The metadata as the checksum reads it: JSON with sorted keys, no spaces, ASCII only
  (NaN and infinities as Python's ``json`` writes them), without the ``checksum`` entry."""
  body = {k: v for k, v in meta.items() if k != "checksum"}
  return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()


def array_checksum(arrays: dict) -> str:
  """sha256 over the arrays in name order: name, dtype, shape, then the C-order bytes (the
  older container's checksum, which covered nothing else)."""
  return _hash_arrays(hashlib.sha256(), arrays).hexdigest()


def _hash_arrays(h, arrays: dict):
  for name in sorted(arrays):
    a = np.ascontiguousarray(arrays[name])
    h.update(name.encode())
    h.update(str(a.dtype).encode())
    h.update(str(a.shape).encode())
    h.update(a.tobytes())
  return h


def checksum(arrays: dict, meta: dict) -> str:
  """sha256 over ``canonical_metadata(meta)``, then the arrays as ``array_checksum`` reads them."""
  h = hashlib.sha256(canonical_metadata(meta))
  return _hash_arrays(h, arrays).hexdigest()


def sign(meta: dict, arrays: dict) -> dict:
  """``meta`` with ``checksum_covers`` and the ``checksum`` of it and ``arrays``."""
  meta = {**{k: v for k, v in meta.items() if k != "checksum"}, "checksum_covers": COVERS}
  return {**meta, "checksum": checksum(arrays, meta)}


def write(path, meta: dict, arrays: dict) -> pathlib.Path:
  """Sign ``meta`` over ``arrays`` and write both to ``path`` atomically: a file already there
  stays whole until the new one replaces it."""
  path = pathlib.Path(path)
  if "metadata" in arrays:
    raise ValueError("'metadata' is the container's own record, not an array name")
  signed = sign(meta, arrays)
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.with_name(path.name + ".tmp.npz")
  try:
    np.savez(tmp, metadata=np.asarray(json.dumps(signed, indent=1)), **arrays)
    tmp.replace(path)
  finally:
    if tmp.exists():
      tmp.unlink()
  return path


def _load(path, error: type[Exception], what: str) -> tuple[dict, dict]:
  """(arrays, metadata) of any file of this container, unchecked; ``error`` if it is not one."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise error(f"{path}: no such {what} file" if not path.exists() else f"{path}: not a file")
  if not zipfile.is_zipfile(path):
    with open(path, "rb") as f:
      zip_start = f.read(4) == b"PK\x03\x04"
    raise error(f"{path}: not a readable .npz {what} file: damaged or truncated" if zip_start
                else f"{path}: not an .npz {what} file (not a zip archive of arrays)")
  try:
    with np.load(path, allow_pickle=False) as f:
      arrays = {k: f[k] for k in f.files}
  except ValueError as e:
    if "pickle" in str(e):  # never load it: pickled objects can run code
      raise error(f"{path}: not an .npz {what} file (it holds pickled Python objects, "
                  "which are never loaded)") from None
    raise error(f"{path}: not a readable .npz {what} file ({e})") from None
  except (OSError, zipfile.BadZipFile, EOFError, KeyError) as e:
    raise error(f"{path}: not a readable .npz {what} file: damaged or truncated ({e})") from None
  if "metadata" not in arrays:
    raise error(f"{path}: not an .npz {what} file (no 'metadata' record)")
  try:
    meta = json.loads(str(arrays.pop("metadata")))
  except json.JSONDecodeError as e:
    raise error(f"{path}: metadata is not valid JSON ({e})") from None
  if not isinstance(meta, dict):
    raise error(f"{path}: metadata is not a JSON object")
  return arrays, meta


def read(path, fmt: str, schema_version: int | tuple[int, ...], error: type[Exception], what: str) -> tuple[dict, dict]:
  """(arrays, metadata) of a ``fmt`` file at ``path``, or ``error`` naming what is wrong:
  not a file of this container, no or malformed metadata, another format or schema version
  (``schema_version``: the one readable, or a tuple of them), the older container, a checksum
  that does not match the metadata and arrays. ``what`` names the file kind in the messages."""
  arrays, meta = _load(path, error, what)
  if meta.get("format") != fmt:
    raise error(f"{path}: format {meta.get('format')!r}, expected {fmt!r}")
  readable = schema_version if isinstance(schema_version, tuple) else (schema_version,)
  if meta.get("schema_version") not in readable:
    raise error(f"{path}: schema version {meta.get('schema_version')!r}; this runtime reads "
                f"version {' or '.join(map(str, readable))}")
  if meta.get("checksum_covers") != COVERS:
    raise error(f"{path}: written by an older mjxdoor whose checksum covers the arrays but "
                f"not the metadata; convert it with `mjxdoor resign {path} --out NEW.npz`")
  if meta.get("checksum") != checksum(arrays, meta):
    raise error(f"{path}: checksum mismatch: the metadata or arrays were changed or damaged")
  return arrays, meta


def resign(path, out) -> pathlib.Path:
  """Convert a file of the older container (checksum over the arrays only) at ``path`` to this
  one at ``out``. Its arrays must still match their old checksum, so a damaged file is never
  blessed; ``out`` must not exist yet, so nothing is overwritten."""
  path, out = pathlib.Path(path), pathlib.Path(out)
  if out.exists():
    raise FileExistsError(f"{out} already exists: choose a new --out (nothing is overwritten)")
  arrays, meta = _load(path, ValueError, "mjxdoor")
  if meta.get("checksum_covers") == COVERS:
    raise ValueError(f"{path}: already in the current container (its checksum covers the "
                     "metadata)")
  if meta.get("checksum") != array_checksum(arrays):
    raise ValueError(f"{path}: its arrays do not match their checksum: damaged, not converted")
  return write(out, meta, arrays)
