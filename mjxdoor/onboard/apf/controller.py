"""One APF control step (SPEC §6): position controller → workspace checker → force/torque
feedback → IK. Pure function of the readings, the task's wishes and the PI's state.

``hand_twist`` is what the task wants the hand to do (base frame, m/s and rad/s, the
position controller's Ẋ_ee,pos); ``base_cmd`` is what the base will do (v, ω) — the
workspace checker's decision, made by the caller so that each subtask can choose how the base
moves. The arm then takes Ẋ_ee = Ẋ_ee,ws + Ẋ_ee,ff through the damped least squares.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor.onboard.apf import arm_model, ik, workspace
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI


@dataclass(frozen=True)
class Command:
  joint_velocity: np.ndarray  # (7,) rad/s
  v: float                    # base speed (m/s)
  omega: float                # base turn rate (rad/s)
  hand_twist: np.ndarray      # (6,) the Ẋ_ee the IK was asked for (base frame)
  feedback: np.ndarray        # (6,) its force-feedback part Ẋ_ee,ff

  @classmethod
  def stop(cls) -> "Command":
    return cls(np.zeros(7), 0.0, 0.0, np.zeros(6), np.zeros(6))


def pose_twist(pos, rot, target_pos, target_rot, gain: float, max_linear: float,
               max_angular: float) -> np.ndarray:
  """Proportional twist (6,) from the pose (``pos``, ``rot``) toward the target, capped."""
  lin = gain * (np.asarray(target_pos) - pos)
  ang = gain * 0.5 * sum(np.cross(rot[:, i], target_rot[:, i]) for i in range(3))
  return np.concatenate([_cap(lin, max_linear), _cap(ang, max_angular)])


def _cap(vec: np.ndarray, limit: float) -> np.ndarray:
  n = np.linalg.norm(vec)
  return vec * (limit / n) if n > limit else vec


def step(frames: arm_model.ArmFrames, q: np.ndarray, wrench_ext: np.ndarray,
         hand_twist: np.ndarray, base_cmd: tuple[float, float], pi: ForcePI,
         cfg: APFConfig, limits: np.ndarray | None = None,
         posture: np.ndarray | None = None) -> Command:
  """Joint velocities and base command for one period.

  ``wrench_ext`` (6,): what the world applies to the hand (base frame, about the grasp
  point); ``limits`` (6,): Ω_ee, Λ_ee for this subtask (default ``cfg.feedback.wrench_limits``);
  ``posture`` (7,) rad: the null-space reference (none: no pull).
  """
  v, omega = base_cmd
  limits = cfg.feedback.wrench_limits if limits is None else limits
  ws = workspace.arm_share(hand_twist, frames.ee_pos, v, omega)
  ff = pi(wrench_ext, limits, cfg.control_dt)
  twist = ws + ff
  pull = None
  if posture is not None:
    pull = cfg.arm.posture_gain * arm_model.joint_error(posture, q)
  arm = cfg.arm
  qd = ik.solve(frames.jacobian, twist, q, cfg.control_dt, damping=arm.ik_damping,
                limit_margin=arm.joint_limit_margin, velocity_scale=arm.joint_velocity_scale,
                posture_velocity=pull)
  return Command(qd, float(v), float(omega), twist, ff)
