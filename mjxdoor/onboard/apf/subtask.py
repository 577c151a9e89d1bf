"""What every subtask returns each period, and small motions they share."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjxdoor.onboard.apf import arm_model, controller, workspace
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import HandState, Readings

RUNNING, DONE, FAILED = "running", "done", "failed"


@dataclass(frozen=True)
class Step:
  command: controller.Command
  status: str = RUNNING
  note: str = ""
  gripper: float | None = None
  """Finger opening to command (m), or None to leave the gripper as it is."""


def rot_z(a: float) -> np.ndarray:
  c, s = np.cos(a), np.sin(a)
  return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def facing(yaw: float) -> np.ndarray:
  """Hand axes in the base frame: approach along heading ``yaw``, z up."""
  return rot_z(yaw)


def joint_move(r: Readings, target: np.ndarray, cfg: APFConfig, base=(0.0, 0.0)):
  """Joint-space P move toward ``target`` (rad), scaled into ``cfg.arm.joint_move_scale`` of the
  velocity limits. Slow on purpose: near q_init joints 1 and 3 are nearly coaxial, and the
  two velocity servos driving fast, opposite turns of the links between them were seen to
  whip the arm around in simulation."""
  qd = cfg.arm.pose_gain * arm_model.joint_error(target, r.q)
  peak = np.max(np.abs(qd) / (arm_model.MAX_VELOCITY * cfg.arm.joint_move_scale))
  qd = qd / peak if peak > 1 else qd
  err = float(np.max(np.abs(arm_model.joint_error(target, r.q))))
  return controller.Command(qd, float(base[0]), float(base[1]), np.zeros(6), np.zeros(6)), err


def hand_to(h: HandState, r: Readings, pos, rot, cfg: APFConfig, pi: ForcePI,
            limits=None, base=(0.0, 0.0), max_linear: float | None = None,
            feedforward=None, carried: bool = False) -> controller.Command:
  """APF step with the position controller aimed at a hand pose (base frame). ``carried``:
  the target rides with the base (ST1), so the arm does not counter the base's motion."""
  twist = controller.pose_twist(h.frames.ee_pos, h.frames.ee_rot, pos, rot, cfg.arm.pose_gain,
                                cfg.arm.max_linear_speed if max_linear is None else max_linear,
                                cfg.arm.max_angular_speed)
  if feedforward is not None:
    twist = twist + feedforward
  if carried:
    twist = twist + workspace.base_twist_at(h.frames.ee_pos, *base)
  return controller.step(h.frames, r.q, h.wrench, twist, base, pi, cfg, limits=limits)
