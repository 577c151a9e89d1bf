"""Grid evaluation on the door, the paper's table layout, and the replay-memory check."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from agents.evaluate import format_grid, make_grid_evaluator, split_by_opening
from agents.replay import ReplayBuffer, Transition, check_fits


def test_grid_evaluator_runs_every_cell_of_every_opening_type_deterministically():
  """The width × yaw grid, cell by cell (width-major), repeated for each opening type the
  environment draws (``psis``); the same key gives the same records. (One program for all
  of it: each grid evaluator compiles its own.)"""
  env = envs.make("door_any", episode={"steps": 2})
  openings = env.config.openings
  assert len(openings) == 4
  widths, yaws = (0.8, 1.2), (-0.2, 0.25)
  act = lambda params, obs: jnp.tanh(params * obs[..., :9])  # a fixed, deterministic policy
  psis = [(o.psi_x, o.psi_y) for o in openings]
  evaluate = make_grid_evaluator(env, act, widths, yaws, episodes=2, psis=psis)
  a = jax.tree.map(np.asarray, evaluate(jnp.float32(0.0), jax.random.PRNGKey(0)))
  b = jax.tree.map(np.asarray, evaluate(jnp.float32(0.0), jax.random.PRNGKey(0)))
  for k in a:
    np.testing.assert_array_equal(a[k], b[k])
  assert a["success_rate"].shape == (16,) and np.all(a["success_rate"] == 0)  # 0.4 s: no door opens
  assert np.all(np.isnan(a["mean_time_s"]))
  np.testing.assert_allclose(a["width"], [0.8, 0.8, 1.2, 1.2] * 4)
  np.testing.assert_allclose(a["yaw"], [-0.2, 0.25, -0.2, 0.25] * 4)
  np.testing.assert_allclose(np.stack([a["psi_x"], a["psi_y"]], 1), np.repeat(psis, 4, 0))
  grids = split_by_opening(a, 4)
  assert [tuple(g["psi_x"]) for g in grids] == [(o.psi_x,) * 4 for o in openings]
  np.testing.assert_allclose(grids[2]["width"], [0.8, 0.8, 1.2, 1.2])
  table = format_grid(grids[0], widths, yaws)
  assert len(table.splitlines()) == 2 + len(yaws) + 1 and "0.8 m" in table and "+0.25" in table


def test_grid_evaluator_opens_the_doors_it_is_given():
  """``doors``: each episode's door dynamics, as ``sim2sim`` hands MJX the C robot's doors.
  Driving into two doors of a cell alike but for a strong closer, the closer's opens less;
  a wrong number of rows is refused by name."""
  from mjxdoor import door_model
  env = envs.make("door_push_ccw", episode={"steps": 3, "force_stop": 0.0, "torque_stop": 0.0})
  drive = lambda params, obs: jnp.zeros(obs.shape[:-1] + (9,)).at[..., 7].set(0.8)
  closer = door_model.DoorDynamics(closer_moment=30.0, closer_damping=20.0)
  doors = [door_model.FIXED.as_tuple(), closer.as_tuple()]
  r = jax.tree.map(np.asarray, make_grid_evaluator(
      env, drive, (0.9,), (0.0,), episodes=2, per_episode=True, doors=doors)(
          None, jax.random.PRNGKey(0)))
  free, held = r["episode_door_angle"][0]
  assert free > 0.05 and held < free - 0.02
  with pytest.raises(ValueError, match="one row per episode"):
    make_grid_evaluator(env, drive, (0.9,), (0.0,), episodes=3, doors=doors)


def test_grid_evaluator_can_start_every_door_ajar():
  """``initial_angle``: every door starts that far open, the hand on the turned leaf's
  handle. A pull door of 1.25 m at 1.2 rad is already wide enough for the robot, so a policy
  that holds still succeeds on the first step there (from a closed door it cannot); an
  angle outside [0, open_angle) is refused by name."""
  from mjxdoor import robot_spec as rs
  env = envs.make("door_pull_ccw", episode={"steps": 2})
  assert rs.clear_width(1.25, 1.2) >= env.config.episode.success_width > rs.clear_width(1.25, 0.0)
  still = lambda params, obs: jnp.zeros(obs.shape[:-1] + (9,))
  r = jax.tree.map(np.asarray, make_grid_evaluator(
      env, still, (1.25,), (0.0,), episodes=1, initial_angle=1.2)(None, jax.random.PRNGKey(0)))
  assert r["success_rate"][0] == 1.0 and r["mean_time_s"][0] == pytest.approx(env.config.control_dt)
  with pytest.raises(ValueError, match="initial_angle"):
    make_grid_evaluator(env, still, (1.25,), (0.0,), initial_angle=2.0)


def test_replay_buffer_ring_and_sampling():
  buf = ReplayBuffer.create(5, obs_size=2, action_size=1)
  def batch(start, n):
    v = jnp.arange(start, start + n, dtype=jnp.float32)
    return Transition(obs=jnp.stack([v, v], 1), action=v[:, None], reward=v,
                      next_obs=jnp.stack([v, v], 1), terminated=jnp.zeros(n))
  buf = buf.add(batch(0, 3))
  assert int(buf.size) == 3 and int(buf.insert) == 3
  buf = buf.add(batch(3, 4))  # wraps: 5 and 6 overwrite rows 0 and 1
  assert int(buf.size) == 5 and int(buf.insert) == 2
  np.testing.assert_array_equal(np.asarray(buf.data.reward), [5, 6, 2, 3, 4])
  sample = buf.sample(jax.random.PRNGKey(0), 64)
  assert set(np.asarray(sample.reward).tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}


def test_replay_that_cannot_fit_is_refused_before_training():
  with pytest.raises(ValueError, match="replay buffer of"):
    check_fits(10**12, 53, 9, jax.devices())
  check_fits(1000, 53, 9, jax.devices())


def test_grid_evaluator_meets_every_handle_type_in_every_cell():
  """``handle="any"``: episode e of each cell has handle type e mod 3, and each type's success
  is read from its own episodes."""
  # A plain door, the monitor off and a later touch forgiven: full speed into the door passes
  # the monitor's 90 N and strikes the leaf once open (tests/test_env.py has both).
  env = envs.make("door_push_ccw", handle="any", doors={"dynamics": "fixed"},
                  episode={"steps": 8, "force_stop": 0.0, "torque_stop": 0.0,
                           "collision_revokes_success": False})
  push = lambda params, obs: jnp.zeros(obs.shape[:-1] + (env.action_size,)).at[..., 7].set(1.0)
  evaluate = make_grid_evaluator(env, push, (0.8, 1.2), (0.0,), episodes=3, per_episode=True)
  res = jax.tree.map(np.asarray, evaluate(None, jax.random.PRNGKey(0)))
  assert res["handle_success_rate"].shape == (2, 3)
  np.testing.assert_array_equal(res["handle_success_rate"], res["episode_success"])
  np.testing.assert_allclose(res["handle_success_rate"].mean(1), res["success_rate"])
  assert res["success_rate"].max() > 0  # driving into a push door opens it
  # Driving the base into the door loads the grasp: the episode's peaks say how much.
  assert res["episode_peak_force"].shape == res["episode_peak_torque"].shape == (2, 3)
  assert res["episode_peak_force"].min() > 5.0 and res["episode_peak_torque"].min() > 0.5
