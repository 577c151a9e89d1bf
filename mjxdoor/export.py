"""The deterministic policy of a run as one ``.npz``: its network, its normaliser and its
contract (``onboard.contract.PolicyContract``: what it reads and commands). Format:
``docs/EXPORT.md``.

Knows no trainer: whoever holds the actor's parameters and the normaliser passes them with the
contract (``agents.sac.runner.export_checkpoint`` restores them from a run's checkpoint for
``mjxdoor export RUN_DIR``; the runner writes the policy at the end of training).
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib

import numpy as np

from agents.normalizer import STD_EPS
from mjxdoor.provenance import commit as code_commit
from mjxdoor.onboard import npzfile
from mjxdoor.onboard.contract import PolicyContract
from mjxdoor.onboard.policy import FORMAT, NORMALIZER_CLIP, SCHEMA_VERSION


def policy_arrays(policy_params, normalizer, normalize: bool) -> tuple[dict, list[str]]:
  """Kernel/bias arrays in layer order (hidden layers, then the mean head) and the normaliser."""
  p = policy_params["params"]
  hidden = sorted((k for k in p if k.startswith("Dense_")), key=lambda k: int(k.split("_")[1]))
  names = [f"hidden_{i}" for i in range(len(hidden))] + ["mean"]
  arrays = {}
  for name, key in zip(names, [*hidden, "mean"]):
    arrays[f"{name}_kernel"] = np.asarray(p[key]["kernel"], np.float32)
    arrays[f"{name}_bias"] = np.asarray(p[key]["bias"], np.float32)
  size = arrays["hidden_0_kernel"].shape[0] if hidden else arrays["mean_kernel"].shape[0]
  if normalize:
    arrays["obs_mean"] = np.asarray(normalizer.mean, np.float32)
    arrays["obs_std"] = np.asarray(normalizer.std, np.float32)
  else:
    arrays["obs_mean"] = np.zeros(size, np.float32)
    arrays["obs_std"] = np.full(size, 1.0, np.float32)
  return arrays, names


def write_policy(path, arrays: dict, names: list[str], contract: PolicyContract,
                 provenance: dict, env_name: str = "", env_config=None) -> pathlib.Path:
  """The policy file at ``path``. ``env_name`` and ``env_config`` (a dataclass) record the
  training environment for people; the robot reads only the ``contract``."""
  if contract.observation_size != arrays["obs_mean"].shape[0]:
    raise ValueError(f"the contract reads {contract.observation_size} inputs, the network "
                     f"{arrays['obs_mean'].shape[0]}")
  meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "contract": contract.to_dict(),
          "layers": names, "activation": "relu", "output": "tanh",
          "normalizer": {"formula": "clip((obs - obs_mean) / obs_std, -c, c)",
                         "clip": NORMALIZER_CLIP, "std_eps": STD_EPS},
          "env": {"name": env_name, "config": json.loads(json.dumps(
              dataclasses.asdict(env_config), default=str)) if env_config else {}},
          "provenance": provenance}
  return npzfile.write(path, meta, arrays)  # atomic: a reader never sees half a file


def write_run_policy(run_dir, policy_params, normalizer, cfg, env_config, step: int,
                     out=None) -> pathlib.Path:
  """The policy and normaliser of a run (``cfg``: its ``ExperimentConfig``; ``env_config``: its
  ``DoorEnvConfig``, whose ``policy_contract()`` the file carries) at ``step`` as ``out``
  (default RUN_DIR/policy.npz)."""
  run_dir = pathlib.Path(run_dir)
  arrays, names = policy_arrays(policy_params, normalizer, cfg.sac.normalize_observations)
  provenance = {"experiment": cfg.name, "run_dir": str(run_dir), "checkpoint_step": int(step),
                "commit": code_commit(), "date": datetime.datetime.now(datetime.timezone.utc).isoformat()}
  out = out or run_dir / "policy.npz"
  return write_policy(out, arrays, names, env_config.policy_contract(), provenance, cfg.env,
                      env_config)
