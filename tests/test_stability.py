"""The default physics survives random actions at the grasped start; coarse physics does not.

Each ``check`` of 20 simulated seconds is ~2000 MuJoCo C steps, well under a second.
"""
import math

import mujoco
import numpy as np
import pytest

from mjxdoor import scene, stability

SECONDS = 20.0
# Seeds whose runs touch the wall or leaf, so the penetration bound is really exercised
# (with the base's traction-limited servo, seeds 0-7 all pass; 1 and 6 touch).
SEEDS = (1, 6)
# A step almost four times the default (with the longer line search that keeps it finite
# for this seed): it sinks into contacts and the weld tears, which the check must see.
COARSE = scene.PhysicsConfig(timestep=0.05, ls_iterations=8)
COARSE_SEED = 1
# Explicit Euler at that step with one solver iteration diverges within seconds (the
# velocity servos' explicit damping); its energy runs away first.
UNSTABLE = scene.PhysicsConfig(timestep=0.05, integrator="euler", iterations=1, ls_iterations=1)
UNSTABLE_SEED = 1


def test_start_state_is_the_grasp():
  """Before any action the hand is on the handle and the weld is satisfied."""
  m, d = stability.grasped_start()
  ee, target = d.site_xpos[m.site("ee").id], d.site_xpos[m.site("grasp_target").id]
  assert np.linalg.norm(ee - target) < 1e-5
  assert stability.weld_error(m, d) < 1e-9
  assert d.ncon == 0


@pytest.mark.parametrize("seed", SEEDS)
def test_default_physics_is_stable(seed):
  r = stability.check(seconds=SECONDS, seed=seed)
  assert r.finite
  assert math.isclose(r.seconds, SECONDS)
  assert r.contact_steps > 0  # else the penetration assert below would be vacuous
  assert 0.0 < r.max_penetration < stability.PENETRATION_BOUND
  assert 0.0 < r.max_kinetic_energy < stability.ENERGY_BOUND
  assert 0.0 < r.max_weld_error < stability.WELD_BOUND
  assert r.passes()


def test_kinetic_energy_matches_mass_matrix():
  """The energy figure is ½ qvel·M·qvel, so the energy bound means what it says."""
  m, d = stability.grasped_start()
  m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
  d.qvel[:] = np.random.default_rng(0).uniform(-1.0, 1.0, m.nv)
  qvel, mass = d.qvel.copy(), np.zeros((m.nv, m.nv))
  mujoco.mj_forward(m, d)
  mujoco.mj_fullM(m, d, mass)
  mujoco.mj_step(m, d)  # its energy is that of the state it starts from, as in check()
  assert 0.0 < d.energy[1] == pytest.approx(0.5 * qvel @ mass @ qvel, rel=1e-9)


def test_coarse_step_is_caught():
  r = stability.check(COARSE, seconds=SECONDS, seed=COARSE_SEED)
  assert r.finite
  assert r.max_penetration > stability.PENETRATION_BOUND
  assert r.max_weld_error > stability.WELD_BOUND
  assert not r.passes()


def test_divergence_is_caught():
  r = stability.check(UNSTABLE, seconds=SECONDS, seed=UNSTABLE_SEED)
  assert not r.finite and r.max_kinetic_energy > stability.ENERGY_BOUND
  assert r.seconds < SECONDS
  assert not r.passes()


def test_reported_integrator_is_used():
  """The check must run the integrator it reports (scene's XML spells it differently)."""
  m, _ = stability.grasped_start(scene.PhysicsConfig(integrator="euler"))
  assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
  assert m.opt.timestep == scene.PhysicsConfig().timestep
