"""The wrist guard around an RL ST4 policy on the robot — numpy only.

An RL policy trained with the hand welded to the handle meets, on the robot, a grasp held by
the fingers' contacts, a door already ajar and an arm moving as ST3 left it. Where it pushes
harder than the monitor allows, the monitor stops the robot (a door half open, a task
failed). The guard sits between the policy and the robot and keeps the wrist inside the
monitor's limits the way APF's own ST4 does:

* **slow down**: above ``guard.rl_guard_force`` (``guard.rl_guard_torque``) the policy's command is
  scaled down, linearly to nothing at ``guard.rl_guard_stop`` of the hard limit, so a door that
  resists is not driven into harder;
* **comply**: the wrench beyond the same soft limits moves the hand with it, through the
  same PI counter velocity and damped-least-squares IK as APF's force feedback;
* **hold caps**: the base moves no faster than APF's while the hand holds the door
  (``base.base_max_v``, ``base.hold_max_omega``): the policy's full-speed base step on taking over
  loaded a bar handle past the sensor's range within one period;
* **ramp**: the task ramps the guarded joint velocities by at most ``guard.rl_guard_acceleration``
  (rad/s²), so taking over from ST3's last command is not a step.

``rl_guard_force = 0`` turns the guard off (the policy's raw commands go to the robot).
"""
from __future__ import annotations

import numpy as np

from mjxdoor.onboard.apf import ik
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.hand_action import sent_unguarded


def slow_down(force: float, torque: float, cfg: APFConfig) -> float:
  """The share (0–1) of the policy's command to send at wrist ``force`` (N) and
  ``torque`` (N·m): 1 below the soft limits, 0 at ``guard.rl_guard_stop`` of the hard ones (a
  soft limit at or above that stop, as under a test's low hard limit, is a plain cut-off)."""
  def share(value, soft, hard):
    stop = max(cfg.guard.rl_guard_stop * hard, soft + 1e-9)
    return float(np.clip((stop - value) / (stop - soft), 0.0, 1.0))
  return min(share(force, cfg.guard.rl_guard_force, cfg.safety.hard_force_limit),
             share(torque, cfg.guard.rl_guard_torque, cfg.safety.hard_torque_limit))


class PolicyGuard:
  """Call once per ST4 period with the readings and the policy's command."""

  def __init__(self, cfg: APFConfig):
    self.cfg = cfg
    self.pi = ForcePI(*cfg.feedback.gains, cfg.feedback.integral_limit)
    f, t = cfg.guard.rl_guard_force, cfg.guard.rl_guard_torque
    self.limits = np.array([f, f, f, t, t, t])
    self.interventions = 0
    """Periods in which the guard slowed the policy or moved the hand with the wrench."""

  @property
  def enabled(self) -> bool:
    return self.cfg.guard.rl_guard_force > 0

  def __call__(self, r: Readings, qd, v: float, omega: float) -> tuple[np.ndarray, float, float]:
    """The guarded (joint velocities (7,), base speed, turn rate). ``qd``: the policy's joint
    velocities (7,), or for a hand-space policy a function of the slow-down share and the
    base command as sent that gives its slowed joint velocities
    (``hand_action.policy_arm``)."""
    cfg = self.cfg
    if not self.enabled:
      return sent_unguarded(qd, v, omega), float(v), float(omega)
    share = slow_down(float(np.linalg.norm(r.force)), float(np.linalg.norm(r.torque)), cfg)
    h = hand_state(r)
    self.interventions += int(share < 1.0 or bool(np.any(np.abs(h.wrench) > self.limits)))
    twist = self.pi(h.wrench, self.limits, cfg.control_dt)
    comply = ik.solve(h.frames.jacobian, twist, r.q, cfg.control_dt, damping=cfg.arm.ik_damping,
                      limit_margin=cfg.arm.joint_limit_margin,
                      velocity_scale=cfg.arm.joint_velocity_scale)
    # The base holds the door as APF's does: no faster than its hold caps.
    b = cfg.base
    v = float(np.clip(share * float(v), -b.base_max_v, b.base_max_v))
    omega = float(np.clip(share * float(omega), -b.hold_max_omega, b.hold_max_omega))
    arm = qd(share, v, omega) if callable(qd) else share * np.asarray(qd, float)
    return arm + comply, v, omega
