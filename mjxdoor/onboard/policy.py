"""The exported ST4 policy on the robot: load, validate, act — numpy only.

File format: ``docs/EXPORT.md``. ``Policy.load`` refuses a malformed, truncated or
mismatched file with ``PolicyFileError`` naming the problem; ``act`` refuses non-finite or
ill-shaped observations with ``ValueError`` naming the bad input. What the policy reads and
commands is its ``contract`` (``onboard.contract.PolicyContract``), read from the file.
"""
from __future__ import annotations

import numpy as np

from mjxdoor.onboard import layout, npzfile
from mjxdoor.onboard.contract import ContractError, PolicyContract

FORMAT = "mjxdoor-policy"
SCHEMA_VERSION = 2
"""2: the ``contract`` record says what the policy reads and commands. 1 (still read, through
``_contract_from_legacy_metadata``): the same spread over ``observation``, ``action`` and the
training environment's ``env.config``."""
LEGACY_SCHEMA_VERSION = 1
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


def _contract_from_legacy_metadata(meta: dict) -> PolicyContract:
  """The contract of a schema-1 file, read where schema 1 kept it: the extras from the
  observation's field names, the space from ``action`` and the speed from its
  ``scale_to_physical`` over the space's limits, the angles and the wrist guard from
  ``env.config`` (absent: no hand-over, no guard, no open angle). Refuses what schema 1
  refused, by name."""
  obs, act = meta.get("observation"), meta.get("action")
  if not isinstance(obs, dict) or not isinstance(act, dict):
    raise ContractError("schema-1 metadata must hold observation and action tables")
  fields = [(f.get("name"), f.get("start"), f.get("stop")) for f in obs.get("fields", [])]
  names = [f[0] for f in fields]
  door_signs, wrench = layout.DOOR_SIGNS_FIELD in names, layout.WRENCH_FIELD in names
  size = layout.observation_size(door_signs, wrench)
  if obs.get("size") != size or act.get("size") != layout.ACTION_SIZE:
    told = [what for what, on in (("the wrist wrench", wrench), ("the door signs ψx, ψy",
                                                                 door_signs)) if on]
    raise ContractError(
        f"policy for {obs.get('size')} inputs / {act.get('size')} actions; the robot provides "
        f"{size} / {layout.ACTION_SIZE}"
        + (f" (53 readings + {' + '.join(told)})" if told else ""))
  if fields and fields != layout.observation_fields(door_signs, wrench):
    raise ContractError(f"observation fields {fields} are not the robot's layout "
                        f"{layout.observation_fields(door_signs, wrench)}")
  space = act.get("space", layout.JOINT_ACTIONS)
  if space not in layout.ACTION_SPACES:
    raise ContractError(f"unknown action space {space!r}; the robot runs "
                        f"{list(layout.ACTION_SPACES)}")
  top = np.asarray(layout.action_scale(space))
  scale = np.asarray(act.get("scale_to_physical", top), np.float64)
  ratio = scale / top if scale.shape == top.shape else np.array([np.nan])
  if not np.all(np.isfinite(ratio)) or np.any(ratio <= 0) or np.any(ratio > 1 + 1e-6) \
      or np.ptp(ratio) > 1e-6:
    raise ContractError(f"action.scale_to_physical must be the robot's {space}-space "
                        f"velocity limits {top.tolist()} times one factor in (0, 1], got "
                        f"{scale.tolist()}")
  env = meta.get("env", {})
  # Schema 1 predates the environment's grouped knobs: its env.config holds the flat names.
  trained = env.get("config", {}) if isinstance(env, dict) else None
  if not isinstance(trained, dict):
    raise ContractError(f"metadata env must be a table with a config table, got {env!r}")
  for key in ("open_angle", "pull_handover_angle"):  # what the task's hand-overs rely on
    value = trained.get(key, 0.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 \
        or not np.isfinite(value):
      raise ContractError(f"env.config.{key} in its metadata must be a finite angle >= 0 "
                          f"(rad), got {value!r}")
  # The file kept only speed × limits: 12 digits give back the environment's own number, whose
  # product with the limits is the file's scale again.
  speed = min(float(f"{ratio[0]:.12g}"), 1.0)
  angle = trained.get("open_angle")
  return PolicyContract(observe_wrench=wrench, observe_door_signs=door_signs, action_space=space,
                        action_speed=speed, open_angle=None if angle is None else float(angle),
                        pull_handover_angle=float(trained.get("pull_handover_angle", 0.0)),
                        wrist_guard=bool(trained.get("wrist_guard", False)))


def _contract_of(meta: dict) -> PolicyContract:
  if meta["schema_version"] == LEGACY_SCHEMA_VERSION:
    return _contract_from_legacy_metadata(meta)
  if "contract" not in meta:
    raise ContractError("metadata has no 'contract' record")
  return PolicyContract.from_dict(meta["contract"])


class Policy:
  """Deterministic policy: ``tanh(μ(normalise(obs)))``."""

  def __init__(self, hidden: list[tuple[np.ndarray, np.ndarray]], head: tuple[np.ndarray, np.ndarray],
               obs_mean: np.ndarray, obs_std: np.ndarray, metadata: dict,
               contract: PolicyContract = PolicyContract()):
    self.hidden, self.head = hidden, head
    self.obs_mean, self.obs_std = obs_mean, obs_std
    self.metadata = metadata
    self.contract = contract
    """What the policy reads and commands, and where its training episodes ended."""
    self.action_scale = np.asarray(contract.action_scale, np.float64)
    """Physical units per unit of action (a policy trained at a fraction of the velocity
    limits commands that fraction)."""

  @classmethod
  def load(cls, path) -> "Policy":
    arrays, meta = npzfile.read(path, FORMAT, (SCHEMA_VERSION, LEGACY_SCHEMA_VERSION),
                                PolicyFileError, "policy")
    try:
      contract = _contract_of(meta)
    except ContractError as e:
      raise PolicyFileError(f"{path}: {e}") from None
    obs_size, act_size = contract.observation_size, layout.ACTION_SIZE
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
    return cls(layers[:-1], layers[-1], mean, std, meta, contract)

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
    given = {}
    if self.contract.observe_wrench:
      if wrench is None:
        raise ValueError("this policy observes the wrist wrench: pass wrench=(fx, fy, fz, "
                         "tx, ty, tz)")
      w = np.asarray(wrench, np.float64)
      if w.shape not in ((layout.WRENCH_SIZE,), (len(obs), layout.WRENCH_SIZE)):
        raise ValueError(f"wrench must have shape ({layout.WRENCH_SIZE},) or "
                         f"({len(obs)}, {layout.WRENCH_SIZE}), got {w.shape}")
      if not np.all(np.isfinite(w)):
        raise ValueError(f"refusing to act on a non-finite wrist_wrench reading: {w.tolist()}")
      given[layout.WRENCH_FIELD] = np.broadcast_to(w, (len(obs), layout.WRENCH_SIZE))
    if self.contract.observe_door_signs:
      if door_signs is None:
        raise ValueError("this policy is told the opening type: pass door_signs=(ψx, ψy)")
      signs = np.asarray(door_signs, np.float64)
      if signs.shape not in ((2,), (len(obs), 2)):
        raise ValueError(f"door_signs must have shape (2,) or ({len(obs)}, 2), got "
                         f"{signs.shape}")
      signs = np.broadcast_to(signs, (len(obs), 2))
      if not np.all(np.abs(signs) == 1.0):
        raise ValueError(f"door_signs must be ±1 (ψx, ψy), got {np.unique(signs).tolist()}")
      given[layout.DOOR_SIGNS_FIELD] = signs
    obs = np.concatenate([obs, *layout.in_order(given)], 1)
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

  def to_physical(self, action) -> np.ndarray:
    """An action in [−1, 1] in physical units: joint velocities (rad/s) or the hand's twist
    (m/s, rad/s) and elbow speed (rad/s), then base v (m/s) and ω (rad/s)."""
    return np.asarray(action) * self.action_scale
