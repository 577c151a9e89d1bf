"""The exported ST4 policy on the robot: load, validate, act — numpy only.

File format: ``docs/EXPORT.md``. ``Policy.load`` refuses a malformed, truncated or
mismatched file with ``PolicyFileError`` naming the problem; ``act`` refuses non-finite or
ill-shaped observations with ``ValueError`` naming the bad input.
"""
from __future__ import annotations

import numpy as np

from mjxdoor.onboard import layout, npzfile

FORMAT = "mjxdoor-policy"
SCHEMA_VERSION = 1
NORMALIZER_CLIP = 10.0


class PolicyFileError(ValueError):
  """The policy file cannot be used as it is."""


def _bad_inputs(obs: np.ndarray) -> str:
  """Where (N, 53) observations are non-finite: the rows, then each field and index."""
  bad = ~np.isfinite(obs)
  rows = np.nonzero(bad.any(1))[0]
  names = []
  for name, sl in layout.OBS_SLICES.items():
    idx = np.nonzero(bad[:, sl].any(0))[0]
    if idx.size:
      names.append(f"{name}[{', '.join(str(i) for i in idx[:5])}]")
  more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
  return f"row {', '.join(str(r) for r in rows[:5])}{more}: {', '.join(names)}"


class Policy:
  """Deterministic policy: ``tanh(μ(normalise(obs)))``."""

  def __init__(self, hidden: list[tuple[np.ndarray, np.ndarray]], head: tuple[np.ndarray, np.ndarray],
               obs_mean: np.ndarray, obs_std: np.ndarray, metadata: dict,
               action_scale=layout.ACTION_SCALE):
    self.hidden, self.head = hidden, head
    self.obs_mean, self.obs_std = obs_mean, obs_std
    self.metadata = metadata
    self.action_scale = np.asarray(action_scale, np.float64)
    """Physical units per unit of action (the file's ``scale_to_physical``: a policy trained
    at a fraction of the velocity limits commands that fraction)."""

  @classmethod
  def load(cls, path) -> "Policy":
    arrays, meta = npzfile.read(path, FORMAT, SCHEMA_VERSION, PolicyFileError, "policy")
    obs_size, act_size = meta["observation"]["size"], meta["action"]["size"]
    fields = [(f.get("name"), f.get("start"), f.get("stop"))
              for f in meta["observation"].get("fields", [])]
    names_in = [f[0] for f in fields]
    door_signs = layout.DOOR_SIGNS_FIELD in names_in
    wrench = layout.WRENCH_FIELD in names_in
    size = layout.observation_size(door_signs, wrench)
    if obs_size != size or act_size != layout.ACTION_SIZE:
      told = [what for what, on in (("the wrist wrench", wrench), ("the door signs ψx, ψy",
                                                                   door_signs)) if on]
      raise PolicyFileError(
          f"{path}: policy for {obs_size} inputs / {act_size} actions; the robot provides "
          f"{size} / {layout.ACTION_SIZE}"
          + (f" (53 readings + {' + '.join(told)})" if told else ""))
    if fields and fields != layout.observation_fields(door_signs, wrench):
      raise PolicyFileError(f"{path}: observation fields {fields} are not the robot's layout "
                            f"{layout.observation_fields(door_signs, wrench)}")
    names = meta.get("layers")
    if not isinstance(names, list) or not names or names[-1] != "mean" \
        or not all(isinstance(n, str) for n in names) or len(set(names)) != len(names):
      raise PolicyFileError(f"{path}: metadata layers must list distinct layer names ending "
                            f"with 'mean', got {names!r}")
    used = [*(f"{l}_{p}" for l in names for p in ("kernel", "bias")), "obs_mean", "obs_std"]
    missing = [n for n in used if n not in arrays]
    if missing:
      raise PolicyFileError(f"{path}: missing arrays {missing}")
    unused = sorted(set(arrays) - set(used))
    if unused:
      raise PolicyFileError(f"{path}: arrays {unused} are used by no layer of the declared "
                            f"network {names}")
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
    space = meta["action"].get("space", layout.JOINT_ACTIONS)
    if space not in layout.ACTION_SPACES:
      raise PolicyFileError(f"{path}: unknown action space {space!r}; the robot runs "
                            f"{list(layout.ACTION_SPACES)}")
    top = np.asarray(layout.action_scale(space))
    scale = np.asarray(meta["action"].get("scale_to_physical", top), np.float64)
    ratio = scale / top if scale.shape == top.shape else np.array([np.nan])
    if not np.all(np.isfinite(ratio)) or np.any(ratio <= 0) or np.any(ratio > 1 + 1e-6) \
        or np.ptp(ratio) > 1e-6:
      raise PolicyFileError(f"{path}: action.scale_to_physical must be the robot's {space}-space "
                            f"velocity limits {top.tolist()} times one factor in (0, 1], got "
                            f"{scale.tolist()}")
    env = meta.get("env", {})
    trained = env.get("config", {}) if isinstance(env, dict) else None
    if not isinstance(trained, dict):
      raise PolicyFileError(f"{path}: metadata env must be a table with a config table, got "
                            f"{env!r}")
    for key in ("open_angle", "pull_handover_angle"):  # what the task's hand-overs rely on
      value = trained.get(key, 0.0)
      if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 \
          or not np.isfinite(value):
        raise PolicyFileError(f"{path}: env.config.{key} in its metadata must be a finite "
                              f"angle >= 0 (rad), got {value!r}")
    return cls(layers[:-1], layers[-1], mean, std, meta, scale)

  @property
  def _field_names(self) -> list:
    return [f.get("name") for f in self.metadata.get("observation", {}).get("fields", [])]

  @property
  def door_signs(self) -> bool:
    """Whether the policy is told the opening type: ``act`` then needs ``door_signs``."""
    if self._field_names:
      return layout.DOOR_SIGNS_FIELD in self._field_names
    return self.obs_mean.shape[0] == layout.OBS_SIZE_WITH_SIGNS

  @property
  def observes_wrench(self) -> bool:
    """Whether the policy sees the wrist's wrench (``layout.WRENCH_FIELD``): ``act`` then
    needs ``wrench``."""
    return layout.WRENCH_FIELD in self._field_names

  def act_batch(self, obs, door_signs=None, wrench=None) -> np.ndarray:
    """Actions (N, 9) in [−1, 1] for observations (N, 53). ``door_signs`` = (ψx, ψy), or
    (N, 2) of them: required by a policy trained with them, ignored by one without.
    ``wrench``: (6,) or (N, 6), the external wrench on the hand (N, N·m; base frame, about
    the grasp point): required by a policy that observes it, ignored by one that does not."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != layout.OBS_SIZE:
      raise ValueError(f"observations must have shape (N, {layout.OBS_SIZE}), got {obs.shape}")
    if not np.all(np.isfinite(obs)):
      raise ValueError(f"refusing to act on non-finite readings: {_bad_inputs(obs)}")
    extras = []
    if self.observes_wrench:
      if wrench is None:
        raise ValueError("this policy observes the wrist wrench: pass wrench=(fx, fy, fz, "
                         "tx, ty, tz)")
      w = np.asarray(wrench, np.float64)
      if w.shape not in ((layout.WRENCH_SIZE,), (len(obs), layout.WRENCH_SIZE)):
        raise ValueError(f"wrench must have shape ({layout.WRENCH_SIZE},) or "
                         f"({len(obs)}, {layout.WRENCH_SIZE}), got {w.shape}")
      if not np.all(np.isfinite(w)):
        raise ValueError(f"refusing to act on a non-finite wrist_wrench reading: {w.tolist()}")
      extras.append(np.broadcast_to(w, (len(obs), layout.WRENCH_SIZE)))
    if self.door_signs:
      if door_signs is None:
        raise ValueError("this policy is told the opening type: pass door_signs=(ψx, ψy)")
      signs = np.asarray(door_signs, np.float64)
      if signs.shape not in ((2,), (len(obs), 2)):
        raise ValueError(f"door_signs must have shape (2,) or ({len(obs)}, 2), got "
                         f"{signs.shape}")
      signs = np.broadcast_to(signs, (len(obs), 2))
      if not np.all(np.abs(signs) == 1.0):
        raise ValueError(f"door_signs must be ±1 (ψx, ψy), got {np.unique(signs).tolist()}")
      extras.append(signs)
    obs = np.concatenate([obs, *extras], 1)
    x = np.clip((obs - self.obs_mean) / self.obs_std, -NORMALIZER_CLIP, NORMALIZER_CLIP)
    for w, b in self.hidden:
      x = np.maximum(x @ w + b, 0.0)
    w, b = self.head
    return np.tanh(x @ w + b)

  def act(self, obs, door_signs=None, wrench=None) -> np.ndarray:
    """Action (9,) in [−1, 1] for one observation (53,) (the door signs and the wrench: see
    act_batch)."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape != (layout.OBS_SIZE,):
      raise ValueError(f"observation must have shape ({layout.OBS_SIZE},), got {obs.shape}")
    return self.act_batch(obs[None], door_signs, wrench)[0]

  @property
  def trained_open_angle(self) -> float | None:
    """Door angle (rad) at which the policy's training episodes ended (the environment's
    ``open_angle``), or None when its file does not say: beyond it the policy never acted."""
    angle = self.metadata.get("env", {}).get("config", {}).get("open_angle")
    return float(angle) if isinstance(angle, (int, float)) else None

  @property
  def trained_pull_handover_angle(self) -> float:
    """Door angle (rad) at which the policy's training episodes handed pull doors over (the
    environment's ``pull_handover_angle``; 0: it was trained to open them alone)."""
    return float(self.metadata.get("env", {}).get("config", {}).get("pull_handover_angle", 0.0))

  @property
  def wrist_guard(self) -> bool:
    """Whether the policy was trained behind the wrist guard (its environment's
    ``wrist_guard``): its commands are then meant to pass through ``apf.rl_guard`` on the
    robot, and simulations of it put the guard in too."""
    return bool(self.metadata.get("env", {}).get("config", {}).get("wrist_guard", False))

  @property
  def action_space(self) -> str:
    """What the 9 actions command (``layout.ACTION_SPACES``): ``"joint"`` velocities, or the
    ``"hand"``'s twist (``hand_action``, which turns it into joint velocities)."""
    return self.metadata.get("action", {}).get("space", layout.JOINT_ACTIONS)

  @property
  def action_speed(self) -> float:
    """The fraction of the velocity limits an action of ±1 commands (the training
    environment's ``action_speed``): MJX evaluations of this policy build their environment
    with it."""
    return float(self.action_scale[0] / layout.action_scale(self.action_space)[0])

  def to_physical(self, action) -> np.ndarray:
    """An action in [−1, 1] in physical units: joint velocities (rad/s) or the hand's twist
    (m/s, rad/s) and elbow speed (rad/s), then base v (m/s) and ω (rad/s)."""
    return np.asarray(action) * self.action_scale
