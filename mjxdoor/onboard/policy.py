"""The exported ST4 policy on the robot: load, validate, act — numpy only.

File format: ``docs/EXPORT.md``. ``Policy.load`` refuses a malformed, truncated or
mismatched file with ``PolicyFileError`` naming the problem; ``act`` refuses non-finite or
ill-shaped observations with ``ValueError`` naming the bad input.
"""
from __future__ import annotations

import hashlib
import json
import zipfile

import numpy as np

from mjxdoor.onboard import layout

FORMAT = "mjxdoor-policy"
SCHEMA_VERSION = 1
NORMALIZER_CLIP = 10.0


class PolicyFileError(ValueError):
  """The policy file cannot be used as it is."""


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


def _bad_inputs(obs: np.ndarray) -> str:
  bad = ~np.isfinite(obs)
  names = []
  for name, sl in layout.OBS_SLICES.items():
    idx = np.nonzero(bad[..., sl].reshape(-1, sl.stop - sl.start).any(0))[0]
    if idx.size:
      names.append(f"{name}[{', '.join(str(i) for i in idx[:5])}]")
  return ", ".join(names)


class Policy:
  """Deterministic policy: ``tanh(μ(normalise(obs)))``."""

  def __init__(self, hidden: list[tuple[np.ndarray, np.ndarray]], head: tuple[np.ndarray, np.ndarray],
               obs_mean: np.ndarray, obs_std: np.ndarray, metadata: dict):
    self.hidden, self.head = hidden, head
    self.obs_mean, self.obs_std = obs_mean, obs_std
    self.metadata = metadata

  @classmethod
  def load(cls, path) -> "Policy":
    try:
      with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
      raise PolicyFileError(f"{path}: not a readable policy file ({e})") from None
    if "metadata" not in arrays:
      raise PolicyFileError(f"{path}: no 'metadata' record")
    try:
      meta = json.loads(str(arrays.pop("metadata")))
    except json.JSONDecodeError as e:
      raise PolicyFileError(f"{path}: metadata is not valid JSON ({e})") from None
    if meta.get("format") != FORMAT:
      raise PolicyFileError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("schema_version") != SCHEMA_VERSION:
      raise PolicyFileError(f"{path}: schema version {meta.get('schema_version')!r}; this "
                            f"runtime reads version {SCHEMA_VERSION}")
    if meta.get("checksum") != checksum(arrays):
      raise PolicyFileError(f"{path}: checksum mismatch: the arrays were changed or damaged")
    obs_size, act_size = meta["observation"]["size"], meta["action"]["size"]
    if obs_size != layout.OBS_SIZE or act_size != layout.ACTION_SIZE:
      raise PolicyFileError(f"{path}: policy for {obs_size} inputs / {act_size} actions; the "
                            f"robot provides {layout.OBS_SIZE} / {layout.ACTION_SIZE}")
    names = meta["layers"]
    missing = [n for n in [*(f"{l}_kernel" for l in names), *(f"{l}_bias" for l in names),
                           "obs_mean", "obs_std"] if n not in arrays]
    if missing:
      raise PolicyFileError(f"{path}: missing arrays {missing}")
    for name, a in arrays.items():
      if not np.all(np.isfinite(a)):
        raise PolicyFileError(f"{path}: array {name!r} holds non-finite values")
    layers = [(arrays[f"{l}_kernel"].astype(np.float64), arrays[f"{l}_bias"].astype(np.float64))
              for l in names]
    width = obs_size
    for l, (w, b) in zip(names, layers):
      if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
        raise PolicyFileError(f"{path}: layer {l!r} has shape {w.shape}/{b.shape}, expected "
                              f"({width}, n)/(n,)")
      width = w.shape[1]
    if width != act_size:
      raise PolicyFileError(f"{path}: the last layer gives {width} outputs, not {act_size}")
    mean, std = arrays["obs_mean"].astype(np.float64), arrays["obs_std"].astype(np.float64)
    if mean.shape != (obs_size,) or std.shape != (obs_size,) or np.any(std <= 0):
      raise PolicyFileError(f"{path}: observation normaliser must be two ({obs_size},) "
                            "arrays with positive std")
    return cls(layers[:-1], layers[-1], mean, std, meta)

  def act_batch(self, obs) -> np.ndarray:
    """Actions (N, 9) in [−1, 1] for observations (N, 53)."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != layout.OBS_SIZE:
      raise ValueError(f"observations must have shape (N, {layout.OBS_SIZE}), got {obs.shape}")
    if not np.all(np.isfinite(obs)):
      raise ValueError(f"refusing to act on non-finite readings: {_bad_inputs(obs)}")
    x = np.clip((obs - self.obs_mean) / self.obs_std, -NORMALIZER_CLIP, NORMALIZER_CLIP)
    for w, b in self.hidden:
      x = np.maximum(x @ w + b, 0.0)
    w, b = self.head
    return np.tanh(x @ w + b)

  def act(self, obs) -> np.ndarray:
    """Action (9,) in [−1, 1] for one observation (53,)."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape != (layout.OBS_SIZE,):
      raise ValueError(f"observation must have shape ({layout.OBS_SIZE},), got {obs.shape}")
    return self.act_batch(obs[None])[0]

  def to_physical(self, action) -> np.ndarray:
    """Joint velocities (rad/s), base v (m/s) and ω (rad/s) for an action in [−1, 1]."""
    return np.asarray(action) * np.asarray(layout.ACTION_SCALE)
