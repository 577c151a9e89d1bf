"""The JAX wrist guard of training (envs.wrist_guard) against the numpy guard the robot runs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import wrist_guard as wg
from mjxdoor.onboard.apf import arm_model, ik, rl_guard
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.force_feedback import ForcePI
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.apf.task import limit_acceleration

CFG = APFConfig()
P = wg.GuardParams.of(CFG)


def test_slow_down_matches_the_robots():
  rng = np.random.default_rng(0)
  for force, torque in rng.uniform([0, 0], [100, 16], (40, 2)):
    want = rl_guard.slow_down(force, torque, CFG)
    assert float(wg.slow_down(force, torque, P)) == pytest.approx(want, abs=1e-6)
  assert float(wg.slow_down(10.0, 2.0, P)) == 1.0 and float(wg.slow_down(80.0, 2.0, P)) == 0.0


def test_pi_twist_matches_force_pi_over_a_sequence():
  rng = np.random.default_rng(1)
  pi = ForcePI(*CFG.feedback.gains, CFG.feedback.integral_limit)
  limits = np.asarray(P.limits, float)
  integral = jnp.zeros(6)
  step = jax.jit(lambda w, i: wg.pi_twist(w, i, P))
  for k in range(12):
    # Loads beyond the limits, then within them (the integral must drain, not hold).
    wrench = rng.normal(0, 40 if k < 8 else 1, 6) * np.array([1, 1, 1, 0.2, 0.2, 0.2])
    want = pi(wrench, limits, CFG.control_dt)
    got, integral = step(jnp.asarray(wrench, jnp.float32), integral)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.asarray(integral), pi.integral, rtol=1e-4, atol=1e-6)


def _postures(n, seed):
  rng = np.random.default_rng(seed)
  lo, hi = np.nan_to_num(arm_model.LOWER, neginf=-np.pi), np.nan_to_num(arm_model.UPPER, posinf=np.pi)
  q = rng.uniform(0.9 * lo, 0.9 * hi, (n, 7))
  # Half of them with a limited joint right at its margin, so the pinning is exercised.
  edge = arm_model.UPPER[1] - CFG.arm.joint_limit_margin - 1e-3
  q[: n // 2, 1] = edge
  return q


def test_ik_solve_matches_the_robots_including_pinned_joints():
  solve = jax.jit(lambda j, t, q: wg.ik_solve(j, t, q, P))
  rng = np.random.default_rng(2)
  pinned = 0
  for q in _postures(16, 3):
    jac = arm_model.forward(q).jacobian
    twist = rng.normal(0, 0.3, 6)
    want = ik.solve(jac, twist, q, CFG.control_dt, damping=CFG.arm.ik_damping,
                    limit_margin=CFG.arm.joint_limit_margin,
                    velocity_scale=CFG.arm.joint_velocity_scale)
    got = np.asarray(solve(jnp.asarray(jac, jnp.float32), jnp.asarray(twist, jnp.float32),
                           jnp.asarray(q, jnp.float32)))
    np.testing.assert_allclose(got, want, rtol=2e-3, atol=2e-4)
    # Would the plain damped least squares have run a joint past its limit within the period?
    plain = ik._dls(jac, twist, CFG.arm.ik_damping)  # pylint: disable=protected-access
    vmax = (arm_model.UPPER - CFG.arm.joint_limit_margin - q) / CFG.control_dt
    vmin = (arm_model.LOWER + CFG.arm.joint_limit_margin - q) / CFG.control_dt
    pinned += int(np.any((plain > vmax) | (plain < vmin)))
  assert pinned >= 2  # the pinning was exercised, not only the plain solve


def test_guard_matches_policy_guard_and_the_tasks_ramp():
  guard = jax.jit(lambda *a: wg.guard(*a, P))
  robot_guard = rl_guard.PolicyGuard(CFG)
  rng = np.random.default_rng(4)
  integral, sent = jnp.zeros(6), np.zeros(7)
  for k, q in enumerate(_postures(8, 5)):
    force = rng.normal(0, 30, 3)
    torque = rng.normal(0, 5, 3)
    r = Readings(q=q, qd=np.zeros(7), effort=np.zeros(7), force=force, torque=torque,
                 base_pose=np.array([-0.8, 0.1, 0.2]), base_vel=np.zeros(3))
    qd_cmd, v, omega = rng.uniform(-0.6, 0.6, 7), rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)
    want_qd, want_v, want_w = robot_guard(r, qd_cmd, v, omega)
    want_qd = limit_acceleration(sent, want_qd, CFG.guard.rl_guard_acceleration * CFG.control_dt)
    h = hand_state(r)
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    got_qd, got_base, integral = guard(
        f32(h.wrench), f32(np.linalg.norm(force)), f32(np.linalg.norm(torque)),
        f32(h.frames.jacobian), f32(q), f32(qd_cmd), f32([v, omega]), integral, f32(sent))
    np.testing.assert_allclose(np.asarray(got_qd), want_qd, rtol=2e-3, atol=2e-4)
    np.testing.assert_allclose(np.asarray(got_base), [want_v, want_w], rtol=1e-5, atol=1e-6)
    sent = want_qd
  # Base caps held: a full-speed base command never passes APF's hold speeds.
  assert abs(want_v) <= CFG.base.base_max_v and abs(want_w) <= CFG.base.hold_max_omega


def test_external_wrench_is_the_robots_for_the_same_reading():
  rng = np.random.default_rng(6)
  q = _postures(1, 7)[0]
  yaw = 0.3
  force_s, torque_s = rng.normal(0, 20, 3), rng.normal(0, 3, 3)
  r = Readings(q=q, qd=np.zeros(7), effort=np.zeros(7), force=force_s, torque=torque_s,
               base_pose=np.array([0.0, 0.0, yaw]), base_vel=np.zeros(3))
  f = arm_model.forward(q)
  c, s = np.cos(yaw), np.sin(yaw)
  rb = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
  sensor_world = rb @ f.sensor_rot
  got = wg.external_wrench(jnp.asarray(sensor_world @ force_s), jnp.asarray(sensor_world @ torque_s),
                           jnp.asarray(rb @ (f.ee_pos - f.sensor_pos)), jnp.asarray(rb))
  np.testing.assert_allclose(np.asarray(got), hand_state(r).wrench, rtol=1e-5, atol=1e-5)
