"""Sim-to-sim: one exported policy in batched MJX and on the MuJoCo C robot, cell by cell.
It drives the learner's environment and evaluator as well as the simulated robot, so it sits
with the benchmark, not in ``mjxdoor.sim`` (which knows no learner)."""
from __future__ import annotations

import numpy as np

from mjxdoor import door_model
from mjxdoor.paper_results import WIDTHS as PAPER_WIDTHS, YAWS as PAPER_YAWS
from mjxdoor.onboard import Policy
from mjxdoor.sim import run_policy


def jax_act(policy: Policy):
  """The exported policy's computation in jax.numpy: ``act(params, obs)`` for the evaluator."""
  import jax.numpy as jnp
  layers = [(jnp.asarray(w), jnp.asarray(b)) for w, b in policy.hidden]
  head = (jnp.asarray(policy.head[0]), jnp.asarray(policy.head[1]))
  mean, std = jnp.asarray(policy.obs_mean), jnp.asarray(policy.obs_std)

  def act(_, obs):
    x = jnp.clip((obs - mean) / std, -10.0, 10.0)
    for w, b in layers:
      x = jnp.maximum(x @ w + b, 0.0)
    return jnp.tanh(x @ head[0] + head[1])

  return act


def policy_env_settings(policy: Policy) -> dict:
  """The environment settings an exported policy's file implies for an MJX evaluation of
  it: what it observes, how fast its actions command, whether the wrist guard is in, where
  its pull episodes were handed over (dotted keys: ``PolicyContract.env_settings``)."""
  return policy.contract.env_settings()


def measure(policy_path, widths=PAPER_WIDTHS, yaws=PAPER_YAWS, episodes: int = 4,
            opening: str = "push_ccw", episode_steps: int = 100, seed: int = 0,
            lidar_rays_per_sector: int | None = None,
            collision_revokes_success: bool = True, door_dynamics: str = "real") -> dict:
  """``collision_revokes_success`` False: a door opened before any collision counts, whatever
  happens after. Both simulators meet the same doors: episode ``e`` of a cell is
  ``door_model.of(door_dynamics, width, seed + e)`` in MJX as on the C robot (drawn apart,
  whether a door has a closer decided more of the gap than the simulators did)."""
  import jax
  import envs
  from agents.evaluate import make_grid_evaluator
  policy = Policy.load(policy_path)
  overrides = {"episode.steps": episode_steps, **policy_env_settings(policy),
               "episode.collision_revokes_success": collision_revokes_success,
               "doors.dynamics": door_dynamics}
  if lidar_rays_per_sector:
    overrides["observation.lidar_rays_per_sector"] = lidar_rays_per_sector
  env = envs.make(f"door_{opening}", **overrides)
  doors = [door_model.of(door_dynamics, w, seed + e).as_tuple()
           for w in widths for _ in yaws for e in range(episodes)]
  evaluate = make_grid_evaluator(env, jax_act(policy), widths, yaws, episodes, doors=doors)
  mjx = jax.tree.map(np.asarray, evaluate(None, jax.random.PRNGKey(seed)))
  c_success = []
  for w in widths:
    for y in yaws:
      runs = [run_policy.run_episode(policy, w, y, opening, steps=episode_steps, seed=seed + e,
                                     collision_revokes_success=collision_revokes_success,
                                     door=door_model.of(door_dynamics, w, seed + e))
              for e in range(episodes)]
      c_success.append(np.mean([r.success for r in runs]))
  c_success = np.asarray(c_success)
  return {"width": mjx["width"].tolist(), "yaw": mjx["yaw"].tolist(),
          "mjx_success": mjx["success_rate"].tolist(), "c_success": c_success.tolist(),
          "mjx_mean": float(mjx["success_rate"].mean()), "c_mean": float(c_success.mean()),
          "max_cell_gap": float(np.max(np.abs(mjx["success_rate"] - c_success))),
          "episodes": episodes, "collision_revokes_success": collision_revokes_success,
          "door_dynamics": door_dynamics}


def report(r: dict) -> str:
  lines = ["| width | yaw | MJX success | MuJoCo C success |", "|---|---|---|---|"]
  for w, y, a, b in zip(r["width"], r["yaw"], r["mjx_success"], r["c_success"]):
    lines.append(f"| {w:g} | {y:+.2f} | {a:.2f} | {b:.2f} |")
  lines.append(f"| mean | | {r['mjx_mean']:.2f} | {r['c_mean']:.2f} |")
  return "\n".join(lines) + f"\nlargest per-cell gap {r['max_cell_gap']:.2f} ({r['episodes']} episodes per cell)"
