"""``physics.impl = "warp"`` against ``"jax"``: the same rollouts, on the CPU.

Three worlds, each with its own door (width, dynamics) from the same reset keys: worlds 1
and 2 stand still holding the handle (the physics is smooth there, so the backends agree
to float32 round-off), world 0 drives its base into the wall until its safety envelope
collides. World 0 is then reset to a fresh door (``warp_reads.where_worlds``, the auto-reset's
merge) and stands still. A wrong world mask on Warp's shared contact pool would give the
still worlds world 2's collision; a wrong envelope margin/gap would hide it; wrong weld rows
would give another grasp force; walls left where ``make_data`` put them would show in the
LiDAR of every door but the default one.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("warp")

from envs import warp_reads
from envs.config import DoorEnvConfig, EpisodeConfig, PhysicsConfig
from envs.door_env import DoorEnv

WORLDS, DRIVE_STEPS, STILL_STEPS = 3, 5, 2
DRIVEN, STILL = 0, [1, 2]
"""World 0 of these keys has a 0.83 m door: its base, driven ahead, meets the wall by step 4."""
CLEARANCE = 0.01
STILL_OBS_ATOL = 2e-3
"""Observation agreement (any unit) of still worlds: joint efforts differ by ≤ 3e-4 N·m,
positions by ≤ 1e-6 (float32 round-off of two solvers); the LiDAR's noise is the same."""
STILL_FORCE_ATOL = 2e-2
"""Grasp force (N) and wrist torque (N·m) agreement of still worlds (measured ≤ 5e-4)."""
STILL_REWARD_ATOL = 1e-3
DRIVEN_DEPTH_ATOL = 1e-2
"""Peak envelope depth (m) agreement of the driven world in a period: 7.7 mm apart at the
first hit (MJX-JAX's contacts let the base sink to 17.9 mm, Warp's stop it at 10.2 mm, the
true shapes touching at the 10 mm clearance), 0.2 mm the period after. A world mask or a
margin gone wrong is off by the whole depth in the other worlds or in the step it begins."""


def _rollout(impl: str):
  cfg = DoorEnvConfig(physics=PhysicsConfig(impl=impl, worlds=WORLDS),
                      episode=EpisodeConfig(collision_clearance=CLEARANCE))
  env = DoorEnv(cfg)
  reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
  depth = jax.jit(jax.vmap(env._contact_depth))  # pylint: disable=protected-access

  @jax.jit
  def redraw(done, fresh, s):
    pick = lambda new, old: jnp.where(done.reshape(done.shape + (1,) * (new.ndim - 1)), new, old)
    return s.replace(pipeline_state=warp_reads.where_worlds(done, fresh.pipeline_state,
                                                            s.pipeline_state),
                     obs=pick(fresh.obs, s.obs), reward=pick(fresh.reward, s.reward),
                     metrics={k: pick(fresh.metrics[k], v) for k, v in s.metrics.items()},
                     info={k: pick(fresh.info[k], v) for k, v in s.info.items()})

  drive = np.zeros((WORLDS, env.action_size), np.float32)
  drive[DRIVEN, 7] = 1.0  # the base full ahead, the arm still
  s = reset(jax.random.split(jax.random.PRNGKey(0), WORLDS))
  out = []

  def record(s):
    out.append({"obs": s.obs, "reward": s.reward, "depth": depth(s.pipeline_state),
                "envelope_depth": s.info["envelope_depth"], **s.metrics})

  record(s)
  for _ in range(DRIVE_STEPS):
    s = step(s, jnp.asarray(drive))
    record(s)
  done = jnp.arange(WORLDS) == DRIVEN
  s = redraw(done, reset(jax.random.split(jax.random.PRNGKey(8), WORLDS)), s)
  record(s)
  for _ in range(STILL_STEPS):
    s = step(s, jnp.zeros_like(jnp.asarray(drive)))
    record(s)
  return jax.tree.map(np.asarray, out)


@pytest.fixture(scope="module")
def rollouts():
  return {impl: _rollout(impl) for impl in ("jax", "warp")}


def test_still_worlds_agree(rollouts):
  """Observations, rewards and every named metric of the still worlds, at every step."""
  for k, (j, w) in enumerate(zip(rollouts["jax"], rollouts["warp"])):
    worlds = STILL if k <= DRIVE_STEPS else list(range(WORLDS))  # world 0 redrawn, still
    np.testing.assert_allclose(w["obs"][worlds], j["obs"][worlds], atol=STILL_OBS_ATOL,
                               err_msg=f"step {k}")
    np.testing.assert_allclose(w["reward"][worlds], j["reward"][worlds],
                               atol=STILL_REWARD_ATOL, err_msg=f"step {k}")
    for name in j:
      if name in ("obs", "reward", "depth"):
        continue
      tol = STILL_FORCE_ATOL if name in ("grasp_force", "wrist_torque") else STILL_REWARD_ATOL
      np.testing.assert_allclose(w[name][worlds], j[name][worlds], atol=tol,
                                 err_msg=f"step {k}, {name}")
    # The grasp really pulls (it is not zero in both): the weld's rows were found.
    if k not in (0, DRIVE_STEPS + 1):  # (reset's metrics are zeros)
      assert (j["grasp_force"][worlds] > 0.05).all()


def test_envelope_collision_is_judged_per_world(rollouts):
  """The driven world's envelope meets the wall under both backends at the same step, with
  the same depth, and only that world collides."""
  jax_run, warp_run = rollouts["jax"], rollouts["warp"]
  coll = lambda run: np.stack([r["collision"] for r in run[1:DRIVE_STEPS + 1]])
  np.testing.assert_array_equal(coll(warp_run), coll(jax_run))
  assert coll(jax_run)[:, DRIVEN].any() and not coll(jax_run)[:, STILL].any()
  for k, (j, w) in enumerate(zip(jax_run, warp_run)):
    # (right after the redraw Warp's pool is still the last step's: the next step rebuilds it)
    worlds = STILL if k == DRIVE_STEPS + 1 else list(range(WORLDS))
    touching = np.maximum(j["depth"][worlds], 0.0)
    np.testing.assert_allclose(np.maximum(w["depth"][worlds], 0.0), touching,
                               atol=DRIVEN_DEPTH_ATOL, err_msg=f"step {k}")
    assert (j["depth"][STILL] <= 0).all() and (w["depth"][STILL] <= 0).all()
    np.testing.assert_array_equal(w["reward/collision"], j["reward/collision"])
    np.testing.assert_allclose(w["envelope_depth"], j["envelope_depth"], atol=1e-4)
  deepest = max(r["depth"][DRIVEN] for r in jax_run[:DRIVE_STEPS + 1])
  assert deepest > 1e-3  # inside the envelope: the test exercises it


def test_unknown_impl_is_refused():
  with pytest.raises(ValueError, match="jax.*warp"):
    PhysicsConfig(impl="cuda")


def test_budgets_hold_every_world():
  assert warp_reads.budgets(ncon=52, nefc=221, worlds=4) == (208, 221)

