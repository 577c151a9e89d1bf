"""``mjxdoor bench-onboard``: latency of the numpy policy and observation builder on this CPU."""
from __future__ import annotations

import platform
import time

import numpy as np

from mjxdoor.onboard import layout
from mjxdoor.onboard.observation import build_observation
from mjxdoor.onboard.policy import Policy

LIDAR_BEAMS = 720  # a 0.5° 2-D scanner's full turn


def random_policy(hidden=(128, 128), seed: int = 0) -> Policy:
  """A policy of the exported shape with random weights (for timing only)."""
  rng = np.random.default_rng(seed)
  sizes = [layout.OBS_SIZE, *hidden, layout.ACTION_SIZE]
  layers = [(rng.normal(0, 1 / np.sqrt(a), (a, b)), np.zeros(b)) for a, b in zip(sizes, sizes[1:])]
  return Policy(layers[:-1], layers[-1], np.zeros(layout.OBS_SIZE), np.ones(layout.OBS_SIZE),
                {"provenance": "random weights"})


def _readings(rng):
  angles = np.linspace(-np.pi, np.pi, LIDAR_BEAMS, endpoint=False)
  return dict(joint_pos=rng.normal(size=7), joint_vel=rng.normal(size=7),
              joint_effort=rng.normal(size=7), ee_pos_base=rng.normal(size=3),
              ee_rot_base=np.eye(3), lidar_ranges=rng.uniform(0.2, 5, LIDAR_BEAMS),
              lidar_angles=angles, base_pose_door=rng.normal(size=3),
              base_vel_door=rng.normal(size=3))


def measure(policy_path=None, calls: int = 20000) -> dict:
  policy = Policy.load(policy_path) if policy_path else random_policy()
  rng = np.random.default_rng(1)
  readings = _readings(rng)
  obs = build_observation(**readings)
  # What a policy takes beyond the readings: ST3's door signs, the F/T sensor's wrench.
  told = {"door_signs": (1.0, 1.0) if policy.contract.observe_door_signs else None,
          "wrench": rng.normal(scale=10.0, size=6) if policy.contract.observe_wrench else None}
  act_times, full_times = np.empty(calls), np.empty(calls)
  for i in range(calls):
    t = time.perf_counter_ns()
    policy.act(obs, **told)
    act_times[i] = time.perf_counter_ns() - t
  for i in range(calls):
    t = time.perf_counter_ns()
    policy.act(build_observation(**readings), **told)
    full_times[i] = time.perf_counter_ns() - t
  pct = lambda a, q: float(np.percentile(a, q)) / 1000.0
  return {"policy": str(policy_path or "random weights (128, 128)"), "calls": calls,
          "cpu": platform.processor() or platform.machine(), "lidar_beams": LIDAR_BEAMS,
          "act_p50_us": pct(act_times, 50), "act_p99_us": pct(act_times, 99),
          "build_act_p50_us": pct(full_times, 50), "build_act_p99_us": pct(full_times, 99)}


def report(r: dict) -> str:
  return (f"policy: {r['policy']}, {r['calls']} calls on {r['cpu']}\n"
          f"act():                      p50 {r['act_p50_us']:.1f} µs   p99 {r['act_p99_us']:.1f} µs\n"
          f"build_observation + act():  p50 {r['build_act_p50_us']:.1f} µs   p99 {r['build_act_p99_us']:.1f} µs "
          f"({r['lidar_beams']} LiDAR beams)")
