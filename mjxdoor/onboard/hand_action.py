"""Hand-space actions (``env.action.space = "hand"``) as joint velocities — numpy, or jax
through ``xp``.

A hand-space policy's first six actions are the hand's twist in the door frame (m/s and
rad/s, the grasp point's), the seventh a motion of the elbow that leaves the hand where it
is, the last two the base's (v, ω) as in joint space (``layout.HAND_ACTION_FIELDS``).
Pulling a door open is then one motion of the hand (along the leaf's arc, turning with it)
whatever the arm's posture and the base's motion. In joint space the same pull is a
posture-dependent mix of seven joint speeds, and any error in the mix turns the hand
against the grasp, which the wrist feels as torque: what stopped every joint-space pull in
the onboard pipeline (docs/BENCHMARKS.md).

The arm gives the hand the twist less what the base's own motion gives it — SPEC §6's
Ẋ_ee,ws = Ẋ_ee,pos − Ẋ_mb, as APF's workspace checker composes them — through the same
damped-least-squares IK as APF's force feedback (``apf.ik`` here; ``envs.wrist_guard.ik_solve``,
its jax twin, in training).
"""
from __future__ import annotations

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.onboard import layout
from mjxdoor.onboard.apf import arm_model, ik
from mjxdoor.onboard.apf.config import APFConfig


def arm_twist(hand_twist_door, base_yaw, v, omega, ee_in_base, xp=np):
  """The twist (6,) the arm must give the hand (base frame, about the grasp point) for the
  hand to move by ``hand_twist_door`` (6,) in the door frame while the base, at ``base_yaw``
  in that frame, moves by (``v``, ``omega``); ``ee_in_base`` (3,) is the grasp point."""
  c, s = xp.cos(base_yaw), xp.sin(base_yaw)

  def in_base(vec):  # the base turns only about the vertical
    return xp.stack([c * vec[0] + s * vec[1], -s * vec[0] + c * vec[1], vec[2]])

  zero = 0.0 * v
  by_base = xp.stack([v - omega * ee_in_base[1], omega * ee_in_base[0], zero, zero, zero, omega])
  return xp.concatenate([in_base(hand_twist_door[:3]), in_base(hand_twist_door[3:6])]) - by_base


def elbow_motion(jac, speed, damping, xp=np):
  """Joint velocities (7,) that swing the elbow at ``speed`` (rad/s of ``rs.ELBOW_JOINT``)
  while moving the hand by nothing, to first order: that joint's motion projected into the
  null space of ``jac`` (6, 7) through the damped pseudo-inverse."""
  velocity = speed * xp.asarray(np.eye(rs.ARM_DOF)[rs.ELBOW_JOINT])
  hand_part = jac.T @ xp.linalg.solve(jac @ jac.T + damping ** 2 * xp.eye(6), jac @ velocity)
  return velocity - hand_part


def within_velocity_limits(qd, max_velocity, xp=np):
  """``qd`` scaled down as a whole (not clipped per joint: that would bend the hand's
  motion) until no joint exceeds ``max_velocity``."""
  peak = xp.max(xp.abs(qd) / max_velocity)
  return xp.where(peak > 1.0, qd / xp.maximum(peak, 1.0), qd)


def joint_command(hand_command, q, base_yaw, v, omega, cfg: APFConfig = APFConfig(),
                  frames: arm_model.ArmFrames | None = None) -> np.ndarray:
  """Joint velocities (7,) rad/s for a hand-space policy's physical arm command
  ``hand_command`` (7,): the door-frame twist (6,) and the elbow speed, at posture ``q``,
  the base at ``base_yaw`` (rad, door frame) commanded (``v``, ``omega``) this period.
  The IK's numbers (damping, joint-limit margin, share of the velocity limits) are APF's."""
  hand_command = np.asarray(hand_command, float)
  if hand_command.shape != (rs.ARM_DOF,) or not np.all(np.isfinite(hand_command)):
    raise ValueError(f"hand command must be 7 finite numbers (twist 6, elbow 1), got "
                     f"{hand_command.tolist()}")
  frames = arm_model.forward(q) if frames is None else frames
  twist = arm_twist(hand_command[:6], float(base_yaw), float(v), float(omega), frames.ee_pos)
  qd = ik.solve(frames.jacobian, twist, np.asarray(q, float), cfg.control_dt,
                damping=cfg.arm.ik_damping, limit_margin=cfg.arm.joint_limit_margin,
                velocity_scale=cfg.arm.joint_velocity_scale)
  qd = qd + elbow_motion(frames.jacobian, hand_command[6], cfg.arm.ik_damping)
  return within_velocity_limits(qd, arm_model.MAX_VELOCITY * cfg.arm.joint_velocity_scale)


def policy_arm(action_space: str, physical_action, q, base_yaw, cfg: APFConfig = APFConfig()):
  """The arm part of a policy's physical action (9,), as the wrist guard takes it: the joint
  velocities (7,) of a joint-space policy; for a hand-space one, a function
  ``(share, v, omega)`` giving the joint velocities of its hand command slowed by ``share``
  while the base moves as sent (``apf.rl_guard.PolicyGuard``; ``sent_unguarded``)."""
  a = np.asarray(physical_action, float)
  if action_space == layout.HAND_ACTIONS:
    return lambda share, v, omega: joint_command(share * a[:rs.ARM_DOF], q, base_yaw, v, omega,
                                                 cfg)
  return a[:rs.ARM_DOF]


def sent_unguarded(arm, v: float, omega: float) -> np.ndarray:
  """The joint velocities of ``policy_arm``'s result where no guard stands between."""
  return arm(1.0, v, omega) if callable(arm) else np.asarray(arm, float)
