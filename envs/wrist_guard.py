"""The onboard wrist guard (``mjxdoor.onboard.apf.rl_guard``) as pure JAX, for training.

On the robot an RL ST4's commands pass through the guard: above the soft force/torque
limits the command is scaled down and the hand complies with the wrench beyond them (APF's
PI counter velocity through damped-least-squares IK), the base is held to APF's hold speeds,
and the joint commands are ramped. A policy trained without it meets on the robot a
controller it never saw; trained with it (``DoorEnvConfig.action.wrist_guard``), it learns on
top of the compliance it will have there. On pull doors that compliance is what turns the hand
with the leaf, the motion whose absence stopped every pull episode at the torque limit.

Every number comes from ``APFConfig`` (its defaults: the guard the robot runs) and
``arm_model`` (joint limits); ``tests/test_wrist_guard.py`` pins each function against its
numpy twin.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxdoor.onboard.apf import arm_model
from mjxdoor.onboard.apf.config import APFConfig


class GuardParams(NamedTuple):
  """The guard's numbers, as arrays (a pytree of constants)."""

  soft_force: float
  soft_torque: float
  stop_force: float        # force (N) at which none of the policy's command passes
  stop_torque: float
  limits: np.ndarray       # (6,) soft limits per wrench axis
  kp: np.ndarray           # (6,)
  ki: np.ndarray           # (6,)
  integral_limit: float
  ik_damping: float
  lower: np.ndarray        # (7,) joint limits less the margin (rad; ±inf: continuous)
  upper: np.ndarray
  max_velocity: np.ndarray  # (7,) rad/s the IK may use
  base_max_v: float
  hold_max_omega: float
  max_change: float        # joint command ramp per control period (rad/s)
  dt: float

  @classmethod
  def of(cls, cfg: APFConfig = APFConfig()) -> "GuardParams":
    f, t = cfg.guard.rl_guard_force, cfg.guard.rl_guard_torque
    kp, ki = cfg.feedback.gains
    return cls(
        soft_force=f, soft_torque=t,
        stop_force=max(cfg.guard.rl_guard_stop * cfg.safety.hard_force_limit, f + 1e-9),
        stop_torque=max(cfg.guard.rl_guard_stop * cfg.safety.hard_torque_limit, t + 1e-9),
        limits=np.array([f, f, f, t, t, t], np.float32),
        kp=np.asarray(kp, np.float32), ki=np.asarray(ki, np.float32),
        integral_limit=cfg.feedback.integral_limit, ik_damping=cfg.arm.ik_damping,
        lower=(arm_model.LOWER + cfg.arm.joint_limit_margin).astype(np.float32),
        upper=(arm_model.UPPER - cfg.arm.joint_limit_margin).astype(np.float32),
        max_velocity=(arm_model.MAX_VELOCITY * cfg.arm.joint_velocity_scale).astype(np.float32),
        base_max_v=cfg.base.base_max_v, hold_max_omega=cfg.base.hold_max_omega,
        max_change=cfg.guard.rl_guard_acceleration * cfg.control_dt, dt=cfg.control_dt)


def slow_down(force, torque, p: GuardParams):
  """Share (0–1) of the policy's command to send at wrist ``force`` (N), ``torque`` (N·m)."""
  share_f = jnp.clip((p.stop_force - force) / (p.stop_force - p.soft_force), 0.0, 1.0)
  share_t = jnp.clip((p.stop_torque - torque) / (p.stop_torque - p.soft_torque), 0.0, 1.0)
  return jnp.minimum(share_f, share_t)


def pi_twist(wrench, integral, p: GuardParams):
  """APF's PI counter velocity (6,) for the wrench beyond the limits, and the new integral
  (it drains by half where an axis is back within its limit, as ``ForcePI``)."""
  err = jnp.sign(wrench) * jnp.maximum(jnp.abs(wrench) - p.limits, 0.0)
  integral = jnp.where(err != 0.0, integral + err * p.dt, 0.5 * integral)
  integral = jnp.clip(integral, -p.integral_limit, p.integral_limit)
  return p.kp * err + p.ki * integral, integral


def ik_solve(jac, twist, q, p: GuardParams):
  """Joint velocities (7,) for ``twist`` at posture ``q``: ``ik.solve`` without a posture
  task. A joint that would leave its limits within the period is pinned at the fastest
  velocity that stops it there and the rest re-solved; then the whole is scaled (not
  clipped) into the velocity limits. A fixed 7 rounds, since jit needs a static loop."""
  n = jac.shape[1]
  vmin, vmax = (p.lower - q) / p.dt, (p.upper - q) / p.dt

  def round_(carry, _):
    qd, free, done = carry
    jf = jac * free[None, :]  # a pinned joint's column out: the DLS gives it nothing
    rest = twist - jac @ jnp.where(free, 0.0, qd)
    sol = jf.T @ jnp.linalg.solve(jf @ jf.T + p.ik_damping ** 2 * jnp.eye(6), rest)
    qd_new = jnp.where(free, sol, qd)
    over = free & ((qd_new > vmax) | (qd_new < vmin))
    qd_new = jnp.where(over, jnp.clip(qd_new, vmin, vmax), qd_new)
    # Once a round pins nothing, the solution stands (later rounds would repeat it).
    qd = jnp.where(done, qd, qd_new)
    free = jnp.where(done, free, free & ~over)
    return (qd, free, done | ~over.any() | ~free.any()), None

  init = (jnp.zeros(n), jnp.ones(n, bool), jnp.zeros((), bool))
  (qd, _, _), _ = jax.lax.scan(round_, init, None, length=n)
  peak = jnp.max(jnp.abs(qd) / p.max_velocity)
  return jnp.where(peak > 1.0, qd / peak, qd)


def external_wrench(force_world, torque_world, lever_arm_world, base_rot):
  """What the world applies to the hand (6,), in the base frame, about the grasp point, from
  what the hand exerts on the sensor (``force_world``, ``torque_world`` about the sensor,
  world frame); ``lever_arm_world`` is sensor → grasp point (``force_feedback``)."""
  f = -force_world
  tau = -torque_world - jnp.cross(lever_arm_world, f)
  return jnp.concatenate([base_rot.T @ f, base_rot.T @ tau])


def guard(wrench, force_norm, torque_norm, jac, q, arm_cmd, base_cmd, integral, sent,
          p: GuardParams):
  """One period of the guard: (arm command (7,), base (v, ω) (2,), new integral, the ramped
  arm command as sent). ``wrench`` is ``external_wrench``'s; ``jac`` (6, 7) the grasp
  point's Jacobian in the base frame; ``sent`` the arm command of the previous period.
  ``arm_cmd``: the policy's joint velocities (7,), or, for a hand-space policy, a function
  of the slow-down share and the base command as sent that gives its slowed joint
  velocities (the arm must make up for the base's motion as it will be, caps included)."""
  share = slow_down(force_norm, torque_norm, p)
  twist, integral = pi_twist(wrench, integral, p)
  comply = ik_solve(jac, twist, q, p)
  base = jnp.stack([jnp.clip(share * base_cmd[0], -p.base_max_v, p.base_max_v),
                    jnp.clip(share * base_cmd[1], -p.hold_max_omega, p.hold_max_omega)])
  policy_arm = arm_cmd(share, base) if callable(arm_cmd) else share * arm_cmd
  qd = policy_arm + comply
  qd = sent + jnp.clip(qd - sent, -p.max_change, p.max_change)
  return qd, base, integral
