"""The paper's published numbers (SPEC §8), in one place, for tables that put ours beside them.

Kang, Seong, Lee, Shim, *A Versatile Door Opening System with Mobile Manipulator through
Adaptive Position-Force Control and Reinforcement Learning*. Pure Python: no imports.
"""
from __future__ import annotations

# Simulation, RL policy, Push-CCW lever door (Gazebo): (width m, initial yaw rad) ->
# (success rate, mean time to open in s). 0.9 m was unseen in the paper's training.
GRID_OPENING = "push_ccw"
GRID_CONTROLLER = "rl"
WIDTHS = (0.75, 0.9, 1.0, 1.25)
YAWS = (-0.3, 0.0, 0.3)
UNSEEN_WIDTHS = (0.9,)
YAW_LABELS = {-0.3: "Left", 0.0: "Center", 0.3: "Right"}
GRID: dict[tuple[float, float], tuple[float, float]] = {
    (1.25, -0.3): (1.0, 8.45), (1.0, -0.3): (1.0, 8.18),
    (0.75, -0.3): (1.0, 11.18), (0.9, -0.3): (1.0, 7.80),
    (1.25, 0.0): (1.0, 11.66), (1.0, 0.0): (1.0, 7.66),
    (0.75, 0.0): (1.0, 6.28), (0.9, 0.0): (1.0, 10.54),
    (1.25, 0.3): (1.0, 9.08), (1.0, 0.3): (1.0, 5.38),
    (0.75, 0.3): (0.50, 14.62), (0.9, 0.3): (0.77, 13.36),
}
# The paper's "Average" row per width, (success rate, time s), as printed.
GRID_AVERAGE: dict[float, tuple[float, float]] = {
    1.25: (1.0, 9.73), 1.0: (1.0, 7.07), 0.75: (0.83, 10.69), 0.9: (0.92, 10.57)}

# Real robot, Push-CCW 0.9 m lever door, APF vs RL (metric -> (APF, RL)); names follow
# mjxdoor.sim.run_policy.EpisodeResult. Units: N, N·m, rad/s².
REAL_WORLD: dict[str, tuple[float, float]] = {
    "mean_force": (8.82, 5.75),
    "mean_torque": (1.29, 0.72),
    "mean_joint_effort": (6.73, 5.41),
    "mean_joint_acc": (0.042, 0.023),
    "mean_joint7_acc": (0.073, 0.040),
}
# Ratios the paper states without the values behind them: APF / RL.
REAL_WORLD_RATIOS: dict[str, float] = {"peak_force": 3.27, "peak_torque": 1.29}


def grid_cell(width: float, yaw: float, tol: float = 1e-6) -> tuple[float, float] | None:
  """The paper's (success rate, time s) for a cell of its grid, or None."""
  for (w, y), v in GRID.items():
    if abs(w - width) < tol and abs(y - yaw) < tol:
      return v
  return None


def grid_average(width: float, tol: float = 1e-6) -> tuple[float, float] | None:
  for w, v in GRID_AVERAGE.items():
    if abs(w - width) < tol:
      return v
  return None


def yaw_label(yaw: float, tol: float = 1e-6) -> str | None:
  for y, name in YAW_LABELS.items():
    if abs(y - yaw) < tol:
      return name
  return None


def real_world_ratio(metric: str) -> float | None:
  """APF/RL as the paper states it or as its two values give it."""
  if metric in REAL_WORLD_RATIOS:
    return REAL_WORLD_RATIOS[metric]
  if metric in REAL_WORLD:
    apf, rl = REAL_WORLD[metric]
    return apf / rl
  return None
