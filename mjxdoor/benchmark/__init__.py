"""``mjxdoor benchmark``: controllers over a grid of door widths × initial yaws.

Controllers: ``rl-mjx`` (the RL policy in batched MJX), ``rl-c`` (the exported numpy policy
on the MuJoCo C robot) and ``apf`` (the adaptive position-force controller on the C robot).
``config`` says what runs, ``runner`` runs it, ``report`` writes grid.json, grid.md, grid.png.
"""
from mjxdoor.benchmark.config import CONTROLLERS, DEFAULT_POLICY, BenchmarkConfig, load
from mjxdoor.benchmark.runner import INTERACTION_METRICS, episode_video, run

__all__ = ["BenchmarkConfig", "CONTROLLERS", "DEFAULT_POLICY", "INTERACTION_METRICS",
           "episode_video", "load", "run"]
