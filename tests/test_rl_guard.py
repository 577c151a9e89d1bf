"""The wrist guard around an RL ST4 (``onboard.apf.rl_guard``): numpy only."""
import numpy as np
import pytest

from mjxdoor.onboard.apf import arm_model
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.readings import Readings
from mjxdoor.onboard.apf.rl_guard import PolicyGuard, slow_down

POSTURE = np.array([0.0, 0.6, 3.14, -2.0, 0.0, 1.0, 1.57])
QD = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.1, 0.05])


def _readings(force_sensor=np.zeros(3), torque_sensor=np.zeros(3)) -> Readings:
  return Readings(POSTURE, np.zeros(7), np.zeros(7), np.asarray(force_sensor, float),
                  np.asarray(torque_sensor, float), np.zeros(3), np.zeros(3))


def test_slow_down_passes_everything_below_the_soft_limits_and_nothing_at_the_stop():
  cfg = APFConfig()
  stop = cfg.guard.rl_guard_stop
  stop_f, stop_t = stop * cfg.safety.hard_force_limit, stop * cfg.safety.hard_torque_limit
  assert slow_down(cfg.guard.rl_guard_force - 1, 0.0, cfg) == 1.0
  assert slow_down(stop_f, 0.0, cfg) == 0.0 and slow_down(200.0, 0.0, cfg) == 0.0
  half_f = 0.5 * (cfg.guard.rl_guard_force + stop_f)
  assert slow_down(half_f, 0.0, cfg) == pytest.approx(0.5)
  # The tighter of force and torque decides.
  assert slow_down(0.0, stop_t, cfg) == 0.0
  assert slow_down(half_f, 0.5 * (cfg.guard.rl_guard_torque + stop_t) + 1.0, cfg) < 0.5


def test_the_guard_passes_a_gentle_policy_unchanged_and_off_passes_anything():
  guard = PolicyGuard(APFConfig())
  qd, v, w = guard(_readings(), QD, 0.2, -0.1)
  np.testing.assert_allclose(qd, QD)
  assert (v, w) == (0.2, -0.1)
  # The base holds the door no faster than APF's own hold caps, however gentle the wrist.
  cfg = APFConfig()
  _, v, w = guard(_readings(), QD, 1.0, -1.5)
  assert (v, w) == (cfg.base.base_max_v, -cfg.base.hold_max_omega)
  off = PolicyGuard(APFConfig().with_changes({"guard.rl_guard_force": 0.0}))
  assert not off.enabled
  qd, v, w = off(_readings(force_sensor=[150.0, 0, 0]), QD, 1.0, -1.5)
  np.testing.assert_allclose(qd, QD)
  assert (v, w) == (1.0, -1.5)


def test_the_guard_slows_the_policy_and_moves_the_hand_with_the_force_beyond_its_limit():
  cfg = APFConfig()
  frames = arm_model.forward(POSTURE)
  # The hand pushes 60 N along its sensor's z: the world pushes back, -z in the base frame.
  push = np.array([0.0, 0.0, 60.0])
  world_on_hand = -(frames.sensor_rot @ push)
  guard = PolicyGuard(cfg)
  qd, v, w = guard(_readings(force_sensor=push), np.zeros(7), 0.2, 0.3)
  share = slow_down(60.0, 0.0, cfg)
  assert 0.0 < share < 1.0
  assert (v, w) == pytest.approx((0.2 * share, 0.3 * share))
  hand_velocity = frames.jacobian[:3] @ qd
  # The hand gives way: it moves with the world's push, not against it.
  assert hand_velocity @ world_on_hand > 0.8 * np.linalg.norm(hand_velocity) * np.linalg.norm(world_on_hand)
  # Beyond the hard limit's stop share, none of the policy's command passes.
  qd_hard, _, _ = PolicyGuard(cfg)(_readings(force_sensor=[0.0, 0.0, 85.0]), QD, 0.2, 0.3)
  qd_only_comply, _, _ = PolicyGuard(cfg)(_readings(force_sensor=[0.0, 0.0, 85.0]), np.zeros(7), 0.2, 0.3)
  np.testing.assert_allclose(qd_hard, qd_only_comply)


def test_a_soft_limit_beyond_the_stop_is_a_plain_cut_off_and_the_stop_a_fraction():
  # Above 0.85 × 90 N, where the ramp would end.
  cfg = APFConfig().with_changes({"guard.rl_guard_force": 80.0})
  assert slow_down(79.9, 0.0, cfg) == 1.0 and slow_down(80.1, 0.0, cfg) == 0.0
  with pytest.raises(ValueError, match="rl_guard_stop"):
    APFConfig().with_changes({"guard.rl_guard_stop": 1.5})
