"""Evidence that ``PhysicsConfig`` is stable: the ST4 start, shaken by random actions.

Training runs billions of MJX steps; a setting that blows up only now and then would quietly
poison the batch. This runs the same model on MuJoCo C (CPU, no JAX), hand welded to the
unlatched door's handle, under random arm and base velocity commands, and records what a
too-coarse step shows first: deep contacts, the weld pulled apart, runaway kinetic energy or
speed, non-finite state. ``python -m mjxdoor.stability`` prints defaults vs alternatives.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import time

import mujoco
import numpy as np

from mjxdoor import kinematics, scene
from mjxdoor import robot_spec as rs

PENETRATION_BOUND = 0.01
"""Deepest contact allowed (m): ten times solimp's 1 mm width; sound contacts stay at a few mm."""
ENERGY_BOUND = 50.0
"""Largest kinetic energy allowed (J). At the robot's own limits the base (34 kg with the arm)
at 1.2 m/s holds 24 J, yaw at 2.75 rad/s 15 J, the arm at every joint's limit 3 J, the door
(1 m) at 1 rad/s 4 J: 46 J summed. These commands use 30 % of the base's limits (the
defaults peak near 11 J over seeds 0-7), so only a blow-up reaches 50 J."""
WELD_BOUND = 0.02
"""Largest grasp-weld position error allowed (m): under the finger pads' 25 mm half-length,
so the handle would still lie between the fingers."""
HOLD_S = 0.2
"""Each random action is held this long (s): the RL env's control period."""
BASE_FRACTION = 0.3
"""Share of the base's velocity limits commanded: a cautious speed next to a door."""
SEEDS = 4
"""Seeds per setting in ``main()``; its table shows the worst of them."""


@dataclasses.dataclass(frozen=True)
class StabilityReport:
  """Worst values over one run (SI units); ``passes()`` compares them with the bounds."""

  physics: scene.PhysicsConfig
  seconds: float
  """Simulated time actually run (s); less than asked only when the state diverged."""
  finite: bool
  """qpos, qvel stayed finite and MuJoCo never reset a diverging qacc (mjWARN_BADQACC)."""
  max_penetration: float
  contact_steps: int
  """Steps with at least one contact: shows that the penetration figure was exercised."""
  max_weld_error: float
  max_kinetic_energy: float
  max_abs_qvel: float
  wall_per_sim_s: float
  """Wall-clock seconds per simulated second on this CPU (one thread, with the bookkeeping)."""

  def passes(self, penetration_bound: float = PENETRATION_BOUND,
             energy_bound: float = ENERGY_BOUND, weld_bound: float = WELD_BOUND) -> bool:
    return (self.finite and self.max_penetration < penetration_bound
            and self.max_kinetic_energy < energy_bound and self.max_weld_error < weld_bound)


def grasped_start(physics: scene.PhysicsConfig = scene.PhysicsConfig(), width: float = 1.0,
                  opening="push_ccw"):
  """Model and data of the ST4 start (as ``envs.door_env``): base at yaw 0 placed so that the
  'ee' site, in the level forward grasp posture, is on 'grasp_target'; weld holding it there."""
  cfg = scene.SceneConfig(width=width, opening=opening, grasped=True, latched=False,
                          finger_joints=False, physics=physics)
  m = scene.load_model(cfg)
  d = mujoco.MjData(m)
  kinematics.place_for_grasp(m, d, 0.0, cfg.opening.psi_y, cfg.handle_height)
  return m, d


def weld_error(m: mujoco.MjModel, d: mujoco.MjData) -> float:
  """Distance (m) between the gripper's weld anchor and where the handle's weld wants it."""
  h, g, eq = m.body("handle").id, m.body("gripper").id, m.eq("grasp").id
  want = d.xpos[h] + d.xmat[h].reshape(3, 3) @ m.eq_data[eq, 3:6]
  have = d.xpos[g] + d.xmat[g].reshape(3, 3) @ m.eq_data[eq, 0:3]
  return float(np.linalg.norm(want - have))


@contextlib.contextmanager
def _quiet_mujoco():
  """Mute MuJoCo's warnings (a diverging setting is expected here and read from d.warning),
  so that they neither flood the output nor write MUJOCO_LOG.TXT into the working directory."""
  previous = mujoco.get_mju_user_warning()
  mujoco.set_mju_user_warning(lambda message: None)
  try:
    yield
  finally:
    mujoco.set_mju_user_warning(previous)


@_quiet_mujoco()
def check(physics: scene.PhysicsConfig = scene.PhysicsConfig(), seconds: float = 20.0,
          seed: int = 0, width: float = 1.0, opening="push_ccw") -> StabilityReport:
  """Run ``seconds`` of random velocity commands from the grasped start; see module doc."""
  m, d = grasped_start(physics, width, opening)
  m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
  rng = np.random.default_rng(seed)
  arm_act = [m.actuator(f"act_{j}").id for j in scene.ARM_JOINTS]
  base_act = [m.actuator(f"act_{j}").id for j in scene.BASE_JOINTS]
  yaw_q = m.jnt_qposadr[m.joint("base_yaw").id]
  arm_scale = np.array([j.max_velocity for j in rs.GEN3_JOINTS])
  base_scale = BASE_FRACTION * np.array([rs.BASE_MAX_V, rs.BASE_MAX_OMEGA])
  hold = max(1, round(HOLD_S / m.opt.timestep))
  n_steps = round(seconds / m.opt.timestep)
  pen = weld = energy = speed = 0.0
  finite, step, touching = True, 0, 0
  start = time.perf_counter()
  while step < n_steps and finite:
    a = rng.uniform(-1.0, 1.0, rs.ARM_DOF + 2)
    d.ctrl[arm_act] = a[:rs.ARM_DOF] * arm_scale
    v, omega = a[rs.ARM_DOF:] * base_scale
    for _ in range(min(hold, n_steps - step)):
      yaw = d.qpos[yaw_q]
      d.ctrl[base_act] = [v * math.cos(yaw), v * math.sin(yaw), omega]
      mujoco.mj_step(m, d)
      step += 1
      # MuJoCo resets the data itself on a diverging acceleration: count that as a blow-up.
      finite = (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
                and d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0)
      if not finite:
        break
      if d.ncon:
        pen, touching = max(pen, float(-d.contact.dist[:d.ncon].min())), touching + 1
      weld = max(weld, weld_error(m, d))
      energy = max(energy, float(d.energy[1]))  # of the step's start state
      speed = max(speed, float(np.abs(d.qvel).max()))
  sim_s = step * m.opt.timestep
  wall = (time.perf_counter() - start) / max(sim_s, m.opt.timestep)
  return StabilityReport(physics, sim_s, finite, pen, touching, weld, energy, speed, wall)


ALTERNATIVES = (
    scene.PhysicsConfig(),
    scene.PhysicsConfig(integrator="euler"),
    scene.PhysicsConfig(integrator="rk4"),
    scene.PhysicsConfig(timestep=0.01, ls_iterations=8),
    scene.PhysicsConfig(iterations=2, ls_iterations=2),
    scene.PhysicsConfig(timestep=0.2 / 12),
    scene.PhysicsConfig(timestep=0.02),
    scene.PhysicsConfig(timestep=0.05),
    scene.PhysicsConfig(timestep=0.05, integrator="euler"),
)
"""The defaults first, then other integrators and coarser steps for comparison."""


def main():
  print(f"{'dt s':>6} it/ls {'integrator':>12} {'sim s':>6} {'finite':>6} {'pen mm':>8} {'contact':>7} "
        f"{'weld mm':>8} {'KE J':>9} {'|qvel|':>9} {'wall/sim':>8} pass", flush=True)
  for p in ALTERNATIVES:
    runs = [check(p, seed=s) for s in range(SEEDS)]
    worst = lambda f: max(getattr(r, f) for r in runs)
    print(f"{p.timestep:>6.4f} {p.iterations}/{p.ls_iterations} {p.integrator:>12} {min(r.seconds for r in runs):>6.1f} "
          f"{str(all(r.finite for r in runs)):>6} {1e3 * worst('max_penetration'):>8.2f} "
          f"{sum(r.contact_steps for r in runs):>7} {1e3 * worst('max_weld_error'):>8.2f} "
          f"{worst('max_kinetic_energy'):>9.3g} {worst('max_abs_qvel'):>9.3g} "
          f"{np.mean([r.wall_per_sim_s for r in runs]):>8.4f} "
          f"{'yes' if all(r.passes() for r in runs) else 'NO'}", flush=True)
  print(f"worst of seeds 0-{SEEDS - 1}, 20 s each, width 1 m, push_ccw; bounds: penetration < "
        f"{1e3 * PENETRATION_BOUND:g} mm, weld < {1e3 * WELD_BOUND:g} mm, KE < {ENERGY_BOUND:g} J")


if __name__ == "__main__":
  main()
