"""The reward of SPEC §4 as named raw terms, weighted in exactly one place (``total``).

r = r_mss + r_ctl
  r_mss = w_opn·opening + w_pss·passing + w_obs·obstacle + w_col·collision
  r_ctl = w_eff·effort + w_pos·joint_limit + w_act·action + w_jacc·joint_acceleration
           + w_int·interaction + w_stop·safety_stop
The control terms and the obstacle term lie in [−1, 0]. ``interaction`` (the force the grasp
transmits beyond a budget, or the wrist torque beyond its own, in [−interaction_cap, 0]) is this project's addition to the paper's
reward; its weight is 0 in the paper's setup. So are ``joint_acceleration`` (the arm's
measured joint acceleration over the period, in [−1, 0]) and ``safety_stop`` (−1 on the step the grasp
force passes the environment's ``episode.force_stop`` or the wrist torque its
``episode.torque_stop``), which is 0 unless a stop is set.
"""
from __future__ import annotations

import jax.numpy as jnp

from envs.config import JOINT_ACCELERATION_SCALE, RewardConfig

TERMS = ("opening", "passing", "obstacle", "collision", "effort", "joint_limit", "action",
         "joint_acceleration", "interaction", "safety_stop")


def pass_potential(base_pose, cfg: RewardConfig):
  """How far the base is from having passed: minus its distance to a goal beyond the
  doorway's centre line, minus the weighted heading error to the wall normal."""
  goal = jnp.asarray([cfg.pass_goal_distance, 0.0])
  heading = (base_pose[2] + jnp.pi) % (2 * jnp.pi) - jnp.pi
  return -jnp.linalg.norm(base_pose[:2] - goal) - cfg.heading_weight * jnp.abs(heading)


def terms(*, angle, prev_angle, potential, prev_potential, lidar, footprint, collided, effort,
          effort_limit, joint_pos, joint_limit, action, grasp_force, wrist_torque=0.0,
          stopped=False, joint_acc=None, open_angle=jnp.inf, cfg: RewardConfig):
  """Raw reward terms (unweighted), each named as in ``TERMS``. The door's opening counts up
  to ``open_angle`` only: a door thrown on past it, into its stop, is not more open.
  ``joint_acc`` is the arm's measured joint acceleration over the period (rad/s², (7,))."""
  # The paper writes r_obs = −min_i S_i, which would reward hugging walls; its intent (and
  # SPEC's) is a penalty that grows as the closest obstacle nears. We use the clearance
  # between the base footprint and each sector's return, zero beyond a safe distance.
  clearance = jnp.min(lidar - footprint)
  proximity = jnp.clip(1.0 - clearance / cfg.obstacle_safe_distance, 0.0, 1.0)
  # Polynomial penalties that rise steeply near the limit, each in [−1, 0].
  effort_ratio = jnp.clip(jnp.abs(effort) / effort_limit, 0.0, 1.0)
  limit_ratio = jnp.clip(jnp.abs(joint_pos) / joint_limit, 0.0, 1.0)
  load = grasp_force / cfg.interaction_force
  if cfg.interaction_torque > 0:
    load = jnp.maximum(load, wrist_torque / cfg.interaction_torque)
  return {
      "opening": jnp.minimum(angle, open_angle) - jnp.minimum(prev_angle, open_angle),
      "passing": potential - prev_potential,
      "obstacle": -(proximity ** 2),
      "collision": -jnp.asarray(collided, jnp.float32),
      "effort": -jnp.mean(effort_ratio ** 2),
      "joint_limit": -jnp.mean(limit_ratio ** cfg.limit_power),
      "action": -jnp.mean(jnp.square(action)),
      # What the paper's comparison measures, as a cost: the joints' velocity change over the
      # period, measured, so that the start from rest and the stop at the open door (the hold)
      # are paid for as well as the motion between. Quadratic: a start spread over several
      # periods costs less than one jolt.
      "joint_acceleration": (jnp.zeros(()) if joint_acc is None else -jnp.mean(
          jnp.minimum(jnp.square(joint_acc / JOINT_ACCELERATION_SCALE), 1.0))),
      # A hand that yanks the door loads the wrist and the door. Free within the force budget,
      # quadratic beyond it and capped high: a penalty that saturated at the budget would make
      # slamming the door open in a few steps the cheapest way, as it did.
      "interaction": -jnp.minimum(jnp.maximum(load - 1.0, 0.0) ** 2, cfg.interaction_cap),
      "safety_stop": -jnp.asarray(stopped, jnp.float32),
  }


def total(raw: dict, cfg: RewardConfig):
  """The one place where the weights meet the terms."""
  return sum(getattr(cfg, name) * raw[name] for name in TERMS)
