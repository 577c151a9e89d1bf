"""Exported policies on their training environment's grid, with and without the wrist guard.

``python experiments/guard_eval.py EXPERIMENT POLICY.npz [POLICY.npz ...] [--guard off on]
[--widths W ...] [--yaws Y ...] [--initial-angle RAD]``

Each policy runs the grid of the experiment's own environment (its stops, its hand-over
postures, every opening type of the env, one episode per handle type per cell, width × yaw
of the paper unless given; the door closed, or ``--initial-angle`` open as ST3 hands it
over), all in one batched MJX program per policy and guard setting, with
the same random key, so the rows compare like with like. ``--guard on`` builds the
environment with ``env.action.wrist_guard``: the commands pass through the robot's guard, as they do
in the onboard pipeline, whatever the policy was trained with.
"""
from __future__ import annotations

import argparse
import json
import time

import mjxdoor  # noqa: F401  (the XLA CPU flag, before jax starts)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from agents.evaluate import PAPER_WIDTHS, PAPER_YAWS, make_grid_evaluator  # noqa: E402
from mjxdoor import experiment  # noqa: E402
from mjxdoor.onboard import Policy  # noqa: E402
from mjxdoor.benchmark.sim2sim import jax_act  # noqa: E402


def evaluate(exp: str, policy_path: str, guard: bool, seed: int = 0, widths=PAPER_WIDTHS,
             yaws=PAPER_YAWS, initial_angle: float = 0.0) -> dict:
  policy = Policy.load(policy_path)
  contract = policy.contract
  told = {"action.wrist_guard": guard, "observation.wrench": contract.observe_wrench,
          "observation.door_signs": contract.observe_door_signs}  # what the policy's inputs need
  overrides = [f"env.{k}={str(v).lower()}" for k, v in told.items()]
  overrides.append(f'env.action.space="{contract.action_space}"')
  cfg = experiment.load(exp, overrides)
  env = cfg.make_env()
  if abs(contract.action_speed - env.config.action.speed) > 1e-6:
    raise ValueError(f"{policy_path} was trained at action speed {contract.action_speed:g}, the "
                     f"experiment's environment runs {env.config.action.speed}")
  openings = env.config.openings
  start = time.perf_counter()
  run = make_grid_evaluator(env, jax_act(policy), widths, yaws, episodes=len(env.config.handles),
                            psis=[(o.psi_x, o.psi_y) for o in openings],
                            start_postures=bool(env.config.doors.start_postures),
                            initial_angle=initial_angle)
  r = jax.tree.map(np.asarray, run(None, jax.random.PRNGKey(seed)))
  per_type = r["success_rate"].reshape(len(openings), -1).mean(1)
  return {"policy": policy_path, "guard": guard, "widths": list(widths), "yaws": list(yaws),
          "initial_angle": initial_angle,
          "grid": float(per_type.mean()),
          **{o.value: float(s) for o, s in zip(openings, per_type)},
          "wall_s": round(time.perf_counter() - start, 1)}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("experiment", help="the experiment whose environment the grid runs in")
  p.add_argument("policies", nargs="+", help="exported policies (.npz)")
  p.add_argument("--guard", nargs="+", choices=["off", "on"], default=["off", "on"])
  p.add_argument("--widths", type=float, nargs="+", default=list(PAPER_WIDTHS))
  p.add_argument("--yaws", type=float, nargs="+", default=list(PAPER_YAWS))
  p.add_argument("--initial-angle", type=float, default=0.0,
                 help="rad the door starts open (ST3 hands over 0.07-0.15); 0: closed")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--json", help="append one JSON line per row here")
  a = p.parse_args(argv)
  for path in a.policies:
    for g in a.guard:
      row = evaluate(a.experiment, path, g == "on", a.seed, a.widths, a.yaws, a.initial_angle)
      print(" ".join(f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in row.items()), flush=True)
      if a.json:
        with open(a.json, "a", encoding="utf-8") as f:
          f.write(json.dumps(row) + "\n")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
