"""``mjxdoor export RUN_DIR``: the deterministic policy of a checkpoint as one ``.npz``.

Reads only the policy parameters and observation statistics out of the orbax checkpoint
(no environment is stepped, no buffer is loaded). Format: ``docs/EXPORT.md``.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib

import jax
import numpy as np
import orbax.checkpoint as ocp

from agents.checkpoint import first_line, quiet_orbax
from agents.normalizer import STD_EPS
from agents.sac.train import Trainer
from mjxdoor import experiment
from mjxdoor.provenance import commit as code_commit
from mjxdoor.onboard import layout
from mjxdoor.onboard import npzfile
from mjxdoor.onboard.policy import FORMAT, NORMALIZER_CLIP, SCHEMA_VERSION


ACTION_UNITS = {layout.JOINT_ACTIONS: "rad/s for the 7 joints, m/s for v, rad/s for ω",
                layout.HAND_ACTIONS: "m/s and rad/s for the hand's twist in the door frame, "
                                     "rad/s for the elbow, m/s for v, rad/s for ω"}


def _layout_record(door_signs: bool = False, action_speed: float = 1.0,
                   wrench: bool = False, action_space: str = layout.JOINT_ACTIONS) -> dict:
  obs = [{"name": n, "start": a, "stop": b}
         for n, a, b in layout.observation_fields(door_signs, wrench)]
  act = [{"name": n, "size": k} for n, k in layout.action_fields(action_space)]
  return {"observation": {"size": layout.observation_size(door_signs, wrench), "fields": obs},
          "action": {"size": layout.ACTION_SIZE, "space": action_space, "fields": act,
                     "range": [-1.0, 1.0],
                     "scale_to_physical": [s * action_speed
                                           for s in layout.action_scale(action_space)],
                     "units": ACTION_UNITS[action_space]}}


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


def write_policy(path, arrays: dict, names: list[str], cfg: experiment.ExperimentConfig,
                 env_config, provenance: dict) -> pathlib.Path:
  door_signs = bool(getattr(env_config, "observe_door_signs", False))
  wrench = bool(getattr(env_config, "observe_wrench", False))
  speed = float(getattr(env_config, "action_speed", 1.0))
  space = getattr(env_config, "action_space", layout.JOINT_ACTIONS)
  meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION,
          **_layout_record(door_signs, speed, wrench, space),
          "layers": names, "activation": "relu", "output": "tanh",
          "normalizer": {"formula": "clip((obs - obs_mean) / obs_std, -c, c)",
                         "clip": NORMALIZER_CLIP, "std_eps": STD_EPS},
          "env": {"name": cfg.env, "config": json.loads(json.dumps(
              dataclasses.asdict(env_config), default=str)) if env_config else {}},
          "provenance": provenance}
  return npzfile.write(path, meta, arrays)  # atomic: a reader never sees half a file


def export(run_dir, step: int | None = None, out=None) -> pathlib.Path:
  run_dir = pathlib.Path(run_dir)
  if not (run_dir / "config.toml").exists():
    raise ValueError(f"{run_dir} is not a run directory (no config.toml)")
  cfg = experiment.load(str(run_dir / "config.toml"))
  directory = (run_dir / "checkpoints").resolve()
  if not directory.is_dir():  # checked first: orbax would create the directory
    raise ValueError(f"no checkpoint in {run_dir}: it has no checkpoints/ directory")
  env = cfg.make_env()
  trainer = Trainer(env, cfg.sac, cfg.train)
  with quiet_orbax():
    mgr = ocp.CheckpointManager(directory, options=ocp.CheckpointManagerOptions(create=False,
                                                                               read_only=True))
    steps = list(mgr.all_steps())
    if not steps:
      raise ValueError(f"no checkpoint in {directory}")
    step = max(steps) if step is None else step
    if step not in steps:
      raise ValueError(f"no checkpoint {step} in {run_dir}; available: {sorted(steps)}")
    try:
      saved = mgr.restore(step, args=ocp.args.StandardRestore())
    except Exception as e:
      raise ValueError(f"checkpoint {step} in {run_dir} could not be read "
                       f"({first_line(e)}); export another step with --checkpoint "
                       f"(available: {sorted(steps)})") from None
  # Policy and normaliser come before the environment state among the saved leaves.
  template = trainer.learner_state(jax.random.PRNGKey(0))
  leaves, treedef = jax.tree.flatten(template)
  restored = jax.tree.unflatten(treedef, [saved.get(f"{i:05d}", x) for i, x in enumerate(leaves)])
  return write_run_policy(run_dir, restored.policy_params, restored.normalizer, cfg, env,
                          int(step), out)


def write_run_policy(run_dir, policy_params, normalizer, cfg: experiment.ExperimentConfig, env,
                     step: int, out=None) -> pathlib.Path:
  """The policy and normaliser of a run at ``step`` as ``out`` (default RUN_DIR/policy.npz)."""
  run_dir = pathlib.Path(run_dir)
  arrays, names = policy_arrays(policy_params, normalizer, cfg.sac.normalize_observations)
  provenance = {"experiment": cfg.name, "run_dir": str(run_dir), "checkpoint_step": int(step),
                "commit": code_commit(), "date": datetime.datetime.now(datetime.timezone.utc).isoformat()}
  out = out or run_dir / "policy.npz"
  return write_policy(out, arrays, names, cfg, getattr(env, "config", None), provenance)
