"""Workspace checker of the APF controller (SPEC §6) and the base's effect on the hand.

The hand must stay within the arm's reach band [μ_min, μ_max], measured horizontally from
joint 1: beyond μ_max the base drives toward the hand, inside μ_min it backs off. Whatever the
base does moves the hand too, so the arm is asked only for the difference,
Ẋ_ee,ws = Ẋ_ee,pos − Ẋ_mb.
"""
from __future__ import annotations

import numpy as np


def reach(ee_pos: np.ndarray, arm_base: np.ndarray) -> float:
  """Horizontal distance (m) from joint 1's axis to the hand."""
  return float(np.hypot(*(ee_pos[:2] - arm_base[:2])))


def reach_speed(ee_pos, arm_base, reach_min: float, reach_max: float, gain: float) -> float:
  """Base speed (m/s, + ahead) that brings the hand back into the reach band: the band's
  violation times ``gain``, projected on the base's heading."""
  r = reach(ee_pos, arm_base)
  ahead = (ee_pos[0] - arm_base[0]) / max(r, 1e-6)
  if r > reach_max:
    return gain * (r - reach_max) * ahead
  if r < reach_min:
    return -gain * (reach_min - r) * max(ahead, 0.3)
  return 0.0


def reach_turn(ee_pos, arm_base, reach_max: float, gain: float, max_omega: float) -> float:
  """Base turn rate (rad/s, + left) that swings joint 1 toward a hand target beyond μ_max
  and off the base's heading: ``reach_speed`` drives only along the heading, and a
  differential drive cannot slide toward a target at its side (an RL pull can leave the base
  turned 1.1 rad to the doorway, the leaf's edge beside it). ``gain`` per radian of bearing."""
  if reach(ee_pos, arm_base) <= reach_max:
    return 0.0
  bearing = np.arctan2(ee_pos[1] - arm_base[1], ee_pos[0] - arm_base[0])
  return float(np.clip(gain * bearing, -max_omega, max_omega))


def base_twist_at(point: np.ndarray, v: float, omega: float) -> np.ndarray:
  """Ẋ_mb: the twist (6,) a base command (v, ω) gives a point fixed to the base, base frame."""
  return np.array([v - omega * point[1], omega * point[0], 0.0, 0.0, 0.0, omega])


def arm_share(hand_twist: np.ndarray, point: np.ndarray, v: float, omega: float) -> np.ndarray:
  """Ẋ_ee,ws = Ẋ_ee,pos − Ẋ_mb: what the arm must add to the base's motion."""
  return hand_twist - base_twist_at(point, v, omega)
