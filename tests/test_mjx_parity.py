"""MJX and MuJoCo C agree on a short rollout of the same world.

Training runs on MJX (float32, XLA); the robot's onboard side, the scripted opener and
most tooling run on MuJoCo C (float64). Both must simulate the same physics, or a policy
learned on one is tested on another. This module takes one world from the environment's
own reset (``envs.make("door_push_ccw").reset_to``), brings that world's model to MuJoCo C
by writing back exactly the per-world fields that ``DoorEnv._world_model`` changes,
applies one fixed, open-loop control sequence for ``N_STEPS`` physics steps in both, and
compares the trajectories.

The comparison is made meaningful in both directions: the same controls must agree within
``QPOS_TOL``/``QVEL_TOL``, and a slightly different control sequence (arm amplitude +10 %)
or a model missing the world's grasp pose must *exceed* them, so the tolerances are neither
vacuous nor so tight that float32 round-off trips them.

Runtime: one jit of ``env.reset_to`` and one of an ``mjx.step`` scan (about 25-30 s cold
on a 2-core CPU, about 14 s with the persistent compile cache of ``tests/conftest.py``);
``env.step`` is never compiled. The MuJoCo C side takes milliseconds.
"""
import mjxdoor  # noqa: F401  (must precede jax: sets the XLA CPU flag MJX needs for speed)

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import envs
from mjxdoor import program_cache

N_STEPS = 50
"""Physics steps compared: 0.5 s at the 0.01 s timestep, 2.5 control periods of the env."""

# Measured (mujoco 4.0.1, jax 0.10.2, CPU): max |Δqpos| ≈ 1.7e-5 and max |Δqvel| ≈ 7e-4
# over the 0.5 s rollout. That is float32 round-off in MJX against float64 in C, amplified
# by the stiff weld (solref 0.01) and the velocity servos: a few float32 ulps per step,
# growing roughly linearly over 50 steps, without contacts to make it chaotic. The
# tolerances leave ~60x (qpos) and ~14x (qvel) headroom over that for other XLA versions
# and CPUs, yet sit ~3x below what a 10 % change of the arm command amplitude produces
# (2.7e-3 and 3.1e-2; asserted in test_tolerance_discriminates), so a real physics
# mismatch (options, a missing per-world field, a different solver) cannot hide in them.
QPOS_TOL = 1e-3
"""Max |Δqpos| between MJX and C over the rollout (rad for hinges, m for slides)."""
QVEL_TOL = 1e-2
"""Max |Δqvel| between MJX and C over the rollout (rad/s, m/s)."""
GRASP_TOL = 2e-3
"""Max distance (m) of the ``ee`` site from ``grasp_target`` in either simulator: the weld
is soft (solref 0.01) and lets the hand drift ≈0.5 mm under the arm's sinusoid; a broken or
misplaced weld drifts centimetres."""
MIN_OPENING = 0.02
"""The forward base push must open the door at least this much (rad) in 0.5 s (measured
≈0.034 rad), so the hinge comparison is of a moving door, not a resting one."""

WORLD_FIELDS = ("body_pos", "body_ipos", "body_mass", "body_inertia", "geom_pos",
                "geom_size", "geom_rbound", "geom_aabb", "site_pos", "jnt_axis", "eq_data",
                "dof_damping", "dof_frictionloss", "jnt_stiffness")
"""The model fields ``DoorEnv._world_model`` rewrites per world (door width and dynamics,
opening type, grasp pose); everything else in the MJX model comes unchanged from
``env.mj_model``."""

ARM_AMPLITUDE = 0.3
"""Arm joint velocity command amplitude (rad/s), well inside every ctrlrange (>= 1.22)."""
BASE_SPEED = 0.1
"""Forward base speed (m/s) along the initial heading: pushes the (push-type) door open."""
BASE_ACCELERATION = 0.5
"""How fast (m/s²) the base reaches ``BASE_SPEED``: its servo stays below its force limit."""


def control_sequence(env, yaw0, arm_amplitude=ARM_AMPLITUDE, base_speed=BASE_SPEED):
  """Open-loop controls, one row per physics step: smooth 2 Hz sinusoids on the seven arm
  velocity servos (phase-shifted per joint so the whole chain moves) and a constant world-
  frame base velocity along the initial heading ``yaw0``.

  Open loop on purpose: a feedback controller would react to each simulator's own state and
  so hide (or amplify) differences; identical inputs isolate the physics.
  """
  ids = env._ids  # pylint: disable=protected-access
  t = np.arange(N_STEPS) * env.mj_model.opt.timestep
  u = np.zeros((N_STEPS, env.mj_model.nu))
  for j, act in enumerate(ids.arm_act):
    u[:, act] = arm_amplitude * np.sin(2 * np.pi * 2.0 * t + 0.7 * j)
  # The base speeds up gently (a step, or even the driver's full 2.5 m/s², asks its servo
  # for more than the wheels' traction for a step: the simulators treat a clamped servo
  # differently, and the comparison is of the physics within the actuators' range).
  speed = np.minimum(base_speed, BASE_ACCELERATION * (t + env.mj_model.opt.timestep))
  u[:, ids.base_act[0]] = speed * np.cos(yaw0)
  u[:, ids.base_act[1]] = speed * np.sin(yaw0)
  lo, hi = env.mj_model.actuator_ctrlrange.T
  assert np.all((u > lo) & (u < hi)), "controls must stay inside ctrlrange (no clipping)"
  return u


def _mjx_rollout(m, d, ctrls):
  """``mjx.step`` over ``ctrls`` in one scan; returns per-step qpos, qvel and site_xpos."""
  def body(d, u):
    d = mjx.step(m, d.replace(ctrl=u))
    return d, (d.qpos, d.qvel, d.site_xpos)
  return jax.lax.scan(body, d, ctrls)[1]


def c_model(env, m, skip=()):
  """``env.mj_model`` with the per-world fields of MJX model ``m`` written back.

  Copying the C model the env was built from (rather than recompiling an XML for the world)
  keeps every derived constant (invweight0, subtree masses, ...) exactly as MJX sees it:
  ``_world_model`` does not recompute them either. ``skip`` leaves fields out, for the
  negative control.
  """
  mj = copy.deepcopy(env.mj_model)
  for name in WORLD_FIELDS:
    if name not in skip:
      getattr(mj, name)[:] = np.asarray(getattr(m, name))
  return mj


def c_rollout(mj, qpos, qvel, ctrls):
  """``mujoco.mj_step`` over ``ctrls`` from (qpos, qvel); per-step qpos, qvel, site_xpos.

  ``site_xpos`` after ``mj_step`` is that of the step's start, as in ``mjx.step``.
  """
  d = mujoco.MjData(mj)
  d.qpos[:], d.qvel[:] = qpos, qvel
  mujoco.mj_forward(mj, d)
  qs, vs, ss = [], [], []
  for u in ctrls:
    d.ctrl[:] = u
    mujoco.mj_step(mj, d)
    qs.append(d.qpos.copy())
    vs.append(d.qvel.copy())
    ss.append(d.site_xpos.copy())
  return np.array(qs), np.array(vs), np.array(ss)


def max_dev(a, b):
  """Max |a − b|, infinite if either holds a non-finite value (a blow-up differs)."""
  a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
  if not (np.isfinite(a).all() and np.isfinite(b).all()):
    return np.inf
  return float(np.abs(a - b).max())


@dataclasses.dataclass
class Parity:
  env: object
  m: object            # MJX model of the world
  mj: object           # MuJoCo C model of the same world
  d: object            # MJX data of the reset state
  qpos0: np.ndarray
  qvel0: np.ndarray
  yaw0: float
  rollout: object      # jitted MJX rollout (compiled once)
  ctrls: np.ndarray
  mjx_traj: tuple
  c_traj: tuple


@pytest.fixture(scope="module")
def parity():
  """One world from ``reset_to`` and the MJX and C rollouts of the reference controls."""
  env = envs.make("door_push_ccw")
  # A door of its own (no closer: its torque is applied by the env's step, not by
  # mjx.step; tests/test_door_model.py has it): heavier, more damped and stiffer than the
  # model's own, so that the per-world door fields must reach the C model.
  door = jnp.asarray([15.0, 0.0, 0.0, 3.0, 1.5, 2.0])
  state = program_cache.jit(env.reset_to)(jax.random.PRNGKey(0), 1.0, 0.1, jnp.array([1.0, 1.0]), door=door)
  info = state.info
  m = env._world_model(info["width"], info["psi"], info["relpose"], info["handle"],  # pylint: disable=protected-access
                       info["door"])
  d = state.pipeline_state
  yaw0 = float(info["yaw0"])
  ctrls = control_sequence(env, yaw0)
  rollout = program_cache.jit(_mjx_rollout)
  mjx_traj = tuple(np.asarray(x) for x in rollout(m, d, jnp.asarray(ctrls, jnp.float32)))
  mj = c_model(env, m)
  qpos0, qvel0 = np.asarray(d.qpos), np.asarray(d.qvel)
  c_traj = c_rollout(mj, qpos0, qvel0, ctrls)
  return Parity(env, m, mj, d, qpos0, qvel0, yaw0, rollout, ctrls, mjx_traj, c_traj)


def test_same_options(parity):
  """Both step with the same integrator, solver, iterations, timestep and flags."""
  o, c = parity.m.opt, parity.mj.opt
  assert c.integrator == int(o.integrator) == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
  assert c.solver == int(o.solver) == mujoco.mjtSolver.mjSOL_NEWTON
  assert c.cone == int(o.cone)
  assert (c.iterations, c.ls_iterations) == (o.iterations, o.ls_iterations)
  assert c.disableflags == int(o.disableflags) and c.enableflags == int(o.enableflags)
  np.testing.assert_allclose(c.timestep, float(o.timestep), rtol=1e-6)
  np.testing.assert_allclose(c.tolerance, float(o.tolerance), rtol=1e-6)


def test_world_fields_written_back(parity):
  """The C model carries this world's fields (float32 values from MJX, exactly)."""
  for name in WORLD_FIELDS:
    np.testing.assert_array_equal(getattr(parity.mj, name),
                                  np.asarray(getattr(parity.m, name), np.float64), err_msg=name)
  assert parity.mj.eq_active0[parity.env._ids.grasp_eq]  # the weld holds the handle


def test_trajectories_agree(parity):
  """Same world, same controls: qpos and qvel agree within the stated tolerances."""
  (qx, vx, _), (qc, vc, _) = parity.mjx_traj, parity.c_traj
  dq, dv = max_dev(qx, qc), max_dev(vx, vc)
  print(f"\nMJX vs C over {N_STEPS} steps: max|dqpos| = {dq:.3g}, max|dqvel| = {dv:.3g}")
  assert dq < QPOS_TOL, f"max |Δqpos| = {dq:.3g} >= {QPOS_TOL}"
  assert dv < QVEL_TOL, f"max |Δqvel| = {dv:.3g} >= {QVEL_TOL}"


def test_door_opens_alike_and_grasp_holds(parity):
  """The door hinge opens by the same angle in both, and the weld keeps the hand on the
  handle in both: the agreement is about the task's own physics, not a resting robot."""
  ids = parity.env._ids  # pylint: disable=protected-access
  (qx, _, sx), (qc, _, sc) = parity.mjx_traj, parity.c_traj
  hinge_x, hinge_c = qx[:, ids.hinge_qpos], qc[:, ids.hinge_qpos]
  assert hinge_c[-1] > MIN_OPENING and hinge_x[-1] > MIN_OPENING, (hinge_x[-1], hinge_c[-1])
  assert max_dev(hinge_x, hinge_c) < QPOS_TOL
  for name, s in (("MJX", sx), ("C", sc)):
    drift = np.linalg.norm(s[:, ids.ee_site] - s[:, ids.grasp_site], axis=-1).max()
    assert drift < GRASP_TOL, f"{name}: ee site {drift:.3g} m from grasp_target"
  assert max_dev(sx[:, ids.ee_site], sc[:, ids.ee_site]) < QPOS_TOL


def test_tolerance_discriminates(parity):
  """The tolerances tell physics apart: with the arm amplitude 10 % larger, MJX and C still
  agree with each other, but both differ from the reference run by more than QPOS_TOL and
  QVEL_TOL; and a C model lacking the world's grasp pose (eq_data) departs far beyond them.
  """
  other = control_sequence(parity.env, parity.yaw0, arm_amplitude=1.1 * ARM_AMPLITUDE)
  qx_b, vx_b, _ = (np.asarray(x) for x in parity.rollout(  # same shapes: no recompile
      parity.m, parity.d, jnp.asarray(other, jnp.float32)))
  qc_b, vc_b, _ = c_rollout(parity.mj, parity.qpos0, parity.qvel0, other)
  assert max_dev(qx_b, qc_b) < QPOS_TOL and max_dev(vx_b, vc_b) < QVEL_TOL

  (qx, vx, _) = parity.mjx_traj
  dq, dv = max_dev(qc_b, qx), max_dev(vc_b, vx)
  print(f"\n+10 % arm amplitude (C) vs reference (MJX): max|dqpos| = {dq:.3g}, "
        f"max|dqvel| = {dv:.3g}")
  assert dq > QPOS_TOL and dv > QVEL_TOL, (dq, dv)

  stale = c_model(parity.env, parity.m, skip=("eq_data",))
  qc_s, _, _ = c_rollout(stale, parity.qpos0, parity.qvel0, parity.ctrls)
  assert max_dev(qc_s, qx) > 10 * QPOS_TOL
