"""The batched MJX door environment: sizes, slices, randomisation, rewards, robustness."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import rewards
from envs.config import JOINT_ACCELERATION_SCALE, RewardConfig
from envs.wrappers import VmapAutoReset
from mjxdoor import robot_spec as rs
from mjxdoor.onboard.layout import OBS_SIZE, OBS_SLICES
from mjxdoor import program_cache

N = 4


@pytest.fixture(scope="module")
def env():
  return envs.make("door_push_ccw")


@pytest.fixture(scope="module")
def fns(env):
  return program_cache.jit(jax.vmap(env.reset)), program_cache.jit(jax.vmap(env.step))


@pytest.fixture(scope="module")
def first(fns):
  reset, step = fns
  s0 = reset(jax.random.split(jax.random.PRNGKey(0), N))
  a = jax.random.uniform(jax.random.PRNGKey(1), (N, 9), minval=-1, maxval=1)
  return s0, step(s0, a), a


def _finite(tree):
  return all(bool(jnp.isfinite(x).all()) for x in jax.tree.leaves(tree)
             if jnp.issubdtype(x.dtype, jnp.floating))


def test_reset_and_step_sizes_and_finiteness(env, first):
  s0, s1, _ = first
  assert env.observation_size == OBS_SIZE == 53 and env.action_size == 9
  for s in (s0, s1):
    assert s.obs.shape == (N, 53) and s.reward.shape == (N,)
    assert _finite(s.obs) and _finite(s.reward) and _finite(s.metrics)
  for term in rewards.TERMS:
    assert f"reward/{term}" in s1.metrics
  for name in ("door_angle", "clear_width", "success", "collision", "time_to_open", "nonfinite"):
    assert name in s1.metrics


HANDOVER = 0.2


@pytest.fixture(scope="module")
def ajar_any():
  """One ``door_any`` program for every opening type, started ajar (where ST3 hands over)
  with pulls handed over past ``HANDOVER``: its reset, its step, and 32 worlds reset, left
  standing still for a step, and pushed by a constant action for one. Fixed doors: no closer
  pushes the ajar leaf back against the hand (``tests/test_door_model.py`` has the closer)."""
  env = envs.make("door_any", doors={"initial_angle_range": (0.1, 0.25), "dynamics": "fixed"},
                  episode={"pull_handover_angle": HANDOVER, "open_angle": 1.75})
  reset, step = program_cache.jit(jax.vmap(env.reset)), program_cache.jit(jax.vmap(env.step))
  s0 = reset(jax.random.split(jax.random.PRNGKey(5), 32))
  return env, s0, step(s0, jnp.zeros((32, 9))), step(s0, jnp.full((32, 9), 0.3))


def test_door_any_resets_and_steps_every_opening_type(ajar_any):
  _, s0, _, pushed_on = ajar_any
  kinds = {tuple(p) for p in np.asarray(s0.info["psi"]).tolist()}
  assert kinds == {(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)}
  assert pushed_on.obs.shape == (32, OBS_SIZE) and _finite(pushed_on.obs)
  assert _finite(pushed_on.reward) and _finite(pushed_on.metrics)


def test_an_ajar_start_puts_the_hand_on_the_handle_of_the_turned_leaf(ajar_any):
  """Episodes may start where ST3 hands over: the leaf ajar, the hand still at its handle."""
  env, s0, still, _ = ajar_any
  angle = np.asarray(s0.pipeline_state.qpos[:, env._ids.hinge_qpos])  # pylint: disable=protected-access
  assert ((angle >= 0.1) & (angle <= 0.25)).all() and np.ptp(angle) > 0.05
  np.testing.assert_allclose(np.asarray(s0.info["prev_angle"]), angle)
  # Standing still, nothing pulls: the grasp is where the hand already was, and the door
  # neither moves nor earns opening reward for the angle it started with (a pull handed
  # over earns the credit of the next test, nothing else).
  handed = np.asarray(still.metrics["handed_over"]) > 0
  assert float(still.metrics["grasp_force"].max()) < 3.0
  assert not still.metrics["collision"].any() and not np.asarray(still.done)[~handed].any()
  np.testing.assert_allclose(np.asarray(still.metrics["door_angle"]), angle, atol=2e-3)
  assert float(np.abs(np.asarray(still.metrics["reward/opening"])[~handed]).max()) < 2e-3
  with pytest.raises(ValueError, match="doors.initial_angle_range"):
    envs.make("door_pull_ccw", **{"doors.initial_angle_range": (0.2, 0.1)})


def test_pull_doors_end_handed_over_at_the_handover_angle_and_push_doors_do_not(ajar_any):
  """``episode.pull_handover_angle``: a pull door past it ends the episode a success, its
  opening term credited with the rest of the way to ``open_angle``; a push door past it goes
  on, and so does a pull short of it."""
  _, s0, s, _ = ajar_any
  pull = np.asarray(s0.info["psi"][:, 0]) < 0
  angle = np.asarray(s.metrics["door_angle"])
  past = angle >= HANDOVER
  assert (pull & past).any() and (pull & ~past).any() and (~pull & past).any()
  handed = pull & past
  np.testing.assert_array_equal(np.asarray(s.metrics["handed_over"]) > 0, handed)
  np.testing.assert_array_equal(np.asarray(s.info["success"]), handed)
  credit = np.where(handed, 1.75 - angle, 0.0)
  np.testing.assert_allclose(np.asarray(s.metrics["reward/opening"]), credit, atol=3e-3)
  # Handed over, the robot holds the door ``hold_time`` more before the episode ends.
  np.testing.assert_array_equal(np.asarray(s.info["hold"]), handed.astype(int))
  assert not np.asarray(s.done).any()


@pytest.mark.parametrize("name", [n for n in envs.names() if n not in ("door_push_ccw", "door_any")])
def test_every_single_type_env_builds_to_the_robots_sizes(name):
  """The single-type environments are ``door_any`` with one opening (whose physics the test
  above steps, every type in one program): each builds its own type's model, of the robot's
  sizes. One of them, Pull-CW (both signs unlike Push-CCW's), is traced through its reset and
  step as well (traced only, not compiled: compiling costs a minute on the CPU; tracing
  each type costs 20 s and the types share every line of both)."""
  env = envs.make(name)
  assert [o.value for o in env.config.openings] == [name.removeprefix("door_")]
  default = envs.make("door_push_ccw").mj_model
  assert (env.mj_model.nq, env.mj_model.nv, env.mj_model.nu) == (default.nq, default.nv, default.nu)
  assert env.observation_size == OBS_SIZE and env.action_size == 9
  if name != "door_pull_cw":
    return
  s0 = jax.eval_shape(jax.vmap(env.reset), jax.random.split(jax.random.PRNGKey(3), 2))
  s1 = jax.eval_shape(jax.vmap(env.step), s0, jax.ShapeDtypeStruct((2, 9), jnp.float32))
  assert s1.obs.shape == (2, OBS_SIZE) and s1.reward.shape == s1.done.shape == (2,)
  assert {f"reward/{term}" for term in rewards.TERMS} <= set(s1.metrics)


def test_grasp_starts_at_the_handle(env, first):
  s0, _, _ = first
  ids = env._ids
  d = s0.pipeline_state
  gap = jnp.linalg.norm(d.site_xpos[:, ids.ee_site] - d.site_xpos[:, ids.grasp_site], axis=-1)
  assert float(gap.max()) < 0.01


def test_every_reset_draws_its_own_door_and_its_model_carries_it(env, first):
  """Real doors (the default): each world's dynamics differ and its model has them."""
  from mjxdoor import door_model
  s0, _, _ = first
  doors = np.asarray(s0.info["door"])
  assert doors.shape == (N, len(door_model.FIELDS)) and len(np.unique(doors[:, 0])) == N
  lo, hi = door_model.HINGE_DAMPING_RANGE
  assert ((doors[:, 3] >= lo) & (doors[:, 3] <= hi)).all()
  one = jax.tree.map(lambda x: x[1], s0.info)
  m = env._world_model(one["width"], one["psi"], one["relpose"], one["handle"], one["door"])  # pylint: disable=protected-access
  dof = env._ids.hinge_dof  # pylint: disable=protected-access
  assert float(m.dof_damping[dof]) == pytest.approx(float(doors[1, 3]))
  assert float(m.dof_frictionloss[dof]) == pytest.approx(float(doors[1, 4]))
  mass = door_model.leaf_mass(float(one["width"]), float(doors[1, 0]))
  assert float(m.body_mass[env._ids.door_body]) == pytest.approx(mass, rel=1e-5)  # pylint: disable=protected-access


def test_commands_reach_the_actuators_through_the_drivers_limits(env, first):
  """From rest, one period of an action ramps each command at its acceleration limit: the
  same ramp, step by step, as ``drive_limits`` in numpy (the C robot's)."""
  from mjxdoor.onboard import drive_limits
  s0, s1, a = first
  target = drive_limits.clip_to_limits(np.asarray(a[0], np.float64) * np.asarray(env._action_scale))  # pylint: disable=protected-access
  sent = np.zeros(9)
  for _ in range(env.config.substeps):
    sent = drive_limits.ramp(sent, target, env.config.physics.timestep)
  np.testing.assert_allclose(np.asarray(s1.info["sent"][0]), sent, atol=1e-5)
  assert (np.abs(sent) <= drive_limits.MAX_ACCELERATION * env.config.control_dt + 1e-9).all()
  assert (np.abs(sent) < np.abs(target) - 1e-3).any()  # some axis was held back


def test_width_yaw_drawn_per_reset_cover_ranges(env, fns):
  reset, _ = fns  # the module's compiled reset, N worlds a call
  keys = jax.random.split(jax.random.PRNGKey(7), 512).reshape(-1, N, 2)
  infos = [reset(k).info for k in keys]
  w = np.concatenate([np.asarray(i["width"]) for i in infos])
  y = np.concatenate([np.asarray(i["yaw0"]) for i in infos])
  lo, hi = env.config.doors.width_range
  assert w.min() >= lo and w.max() <= hi and w.min() < lo + 0.02 and w.max() > hi - 0.02
  ylo, yhi = env.config.doors.yaw_range
  assert y.min() >= ylo and y.max() <= yhi and y.min() < ylo + 0.01 and y.max() > yhi - 0.01
  assert len(np.unique(w)) == len(w)


def test_the_time_limit_truncates_and_auto_reset_redraws_the_door():
  """At ``episode.steps`` an episode ends as a truncation, not a termination, and the
  batched wrapper starts the next one on a freshly drawn door."""
  env = envs.make("door_push_ccw", episode={"steps": 2})
  batched = VmapAutoReset(env)
  s = program_cache.jit(batched.reset)(jax.random.split(jax.random.PRNGKey(5), N))
  step = program_cache.jit(batched.step)
  widths = [np.asarray(s.info["width"])]
  for episode in range(2):
    s = step(s, jnp.zeros((N, 9)))
    assert not bool(s.done.any()) and int(s.info["step"][0]) == 1
    s = step(s, jnp.zeros((N, 9)))
    widths.append(np.asarray(s.info["width"]))
    assert bool((s.done > 0).all()) and bool((s.info["truncation"] > 0).all())
  assert np.all(widths[0] != widths[1]) and np.all(widths[1] != widths[2])
  assert np.all(np.asarray(s.info["episodes"]) == 2)
  assert int(s.info["step"][0]) == 0  # fresh episode after the reset


def test_same_seed_same_trajectory(fns):
  reset, step = fns

  def run(seed):
    s = reset(jax.random.split(jax.random.PRNGKey(seed), N))
    key = jax.random.PRNGKey(seed + 100)
    for _ in range(3):
      key, k = jax.random.split(key)
      s = step(s, jax.random.uniform(k, (N, 9), minval=-1, maxval=1))
    return np.asarray(s.obs)

  a, b, c = run(11), run(11), run(12)
  np.testing.assert_array_equal(a, b)
  assert not np.allclose(a, c)


def _obs(env, m, d, key):
  return np.asarray(env._observation(m, d, key)[0])


def _changed(a, b, tol=1e-6):
  return {name for name, sl in OBS_SLICES.items() if np.abs(a[sl] - b[sl]).max() > tol}


def test_observation_slices_move_only_with_their_quantity(env, first):
  from mujoco import mjx
  s0, _, _ = first
  s = jax.tree.map(lambda x: x[0], s0)
  info, ids = s.info, env._ids
  m = env._world_model(info["width"], info["psi"], info["relpose"])
  key = jax.random.PRNGKey(9)
  fwd = program_cache.jit(mjx.forward)
  d = fwd(m, s.pipeline_state)
  base = _obs(env, m, d, key)
  # Turning joint 3 moves the arm (q, hand pose, its gravity load), not the base or LiDAR.
  d3 = fwd(m, d.replace(qpos=d.qpos.at[ids.arm_qpos[2]].add(0.3)))
  o3 = _obs(env, m, d3, key)
  assert {"joint_pos", "ee_pose"} <= _changed(base, o3) <= {"joint_pos", "ee_pose", "joint_effort"}
  assert np.flatnonzero(np.abs(o3[OBS_SLICES["joint_pos"]] - base[OBS_SLICES["joint_pos"]]) > 1e-6).tolist() == [2]
  # Moving a wall changes the LiDAR slice only.
  mw = m.tree_replace({"geom_pos": m.geom_pos.at[ids.wall_right_geom, 1].add(-0.3)})
  assert _changed(base, _obs(env, mw, fwd(mw, d), key)) == {"lidar"}
  # Driving the base changes its pose and the LiDAR, not the arm.
  db = fwd(m, d.replace(qpos=d.qpos.at[ids.base_qpos[0]].add(-0.2)))
  assert _changed(base, _obs(env, m, db, key)) == {"base_pose", "lidar"}
  # Base velocity shows in base_vel (and the joints' reaction), never in the pose slices.
  dv = fwd(m, d.replace(qvel=d.qvel.at[ids.base_dof[0]].set(0.3)))
  changed = _changed(base, _obs(env, m, dv, key))
  assert "base_vel" in changed and not changed & {"base_pose", "lidar", "joint_pos", "ee_pose"}


def test_lidar_sees_the_wall_at_the_right_range(env, first):
  s0, _, _ = first
  s = jax.tree.map(lambda x: x[0], s0)
  info, ids = s.info, env._ids
  m = env._world_model(info["width"], info["psi"], info["relpose"])
  clean = np.asarray(env._lidar(m, s.pipeline_state))
  lidar_x = float(s.pipeline_state.site_xpos[ids.lidar_site][0])
  # Straight ahead (the two middle sectors) the beam meets the wall face or the closed leaf.
  ahead = clean[9:11].min()
  expected = -rs.DOOR_THICKNESS / 2 - lidar_x
  assert abs(ahead - expected) < 0.05 or abs(ahead - (-rs.WALL_THICKNESS / 2 - lidar_x)) < 0.05


def _calm_step(cfg):
  """``rewards.terms`` arguments of a step that opens a little and touches nothing."""
  return dict(angle=0.2, prev_angle=0.1, potential=-1.0, prev_potential=-1.2,
              lidar=jnp.full(20, 3.0), footprint=jnp.full(20, 0.3), collided=False,
              effort=jnp.zeros(7), effort_limit=jnp.full(7, 39.0), joint_pos=jnp.zeros(3),
              joint_limit=jnp.full(3, 2.0), action=jnp.zeros(9), grasp_force=0.0, cfg=cfg)


def test_reward_terms_have_the_right_sign():
  cfg = RewardConfig()
  kw = _calm_step(cfg)
  t = rewards.terms(**kw)
  assert t["opening"] > 0 and t["passing"] > 0
  assert t["obstacle"] == 0 and t["collision"] == 0 and t["effort"] == 0
  assert t["joint_limit"] == 0 and t["action"] == 0 and t["interaction"] == 0
  t = rewards.terms(**{**kw, "angle": 0.0, "potential": -1.5, "lidar": jnp.full(20, 0.35),
                       "collided": True, "effort": jnp.full(7, 30.0),
                       "joint_pos": jnp.full(3, 1.98), "action": jnp.ones(9),
                       "grasp_force": 3.0 * cfg.interaction_force})
  assert t["opening"] < 0 and t["passing"] < 0 and -1 <= t["obstacle"] < -0.5
  assert t["collision"] == -1 and -1 <= t["effort"] < -0.5
  assert -1 <= t["joint_limit"] < -0.9 and t["action"] == -1
  assert t["interaction"] == -min(4.0, cfg.interaction_cap)  # 3× the budget: (3 − 1)²
  within = rewards.terms(**{**kw, "grasp_force": 0.9 * cfg.interaction_force})["interaction"]
  twice = rewards.terms(**{**kw, "grasp_force": 2.0 * cfg.interaction_force})["interaction"]
  huge = rewards.terms(**{**kw, "grasp_force": 50.0 * cfg.interaction_force})["interaction"]
  assert within == 0 and twice == pytest.approx(-1.0) and huge == -cfg.interaction_cap
  # A torque budget: the term follows whichever load is further beyond its budget; without
  # one, the wrist torque is not looked at.
  assert rewards.terms(**{**kw, "wrist_torque": 100.0})["interaction"] == 0
  tcfg = RewardConfig(interaction_torque=6.0)
  light = {**kw, "cfg": tcfg, "grasp_force": 0.5 * cfg.interaction_force}
  assert rewards.terms(**{**light, "wrist_torque": 5.0})["interaction"] == 0
  assert rewards.terms(**{**light, "wrist_torque": 12.0})["interaction"] == pytest.approx(-1.0)
  heavy = rewards.terms(**{**light, "grasp_force": 3.0 * cfg.interaction_force, "wrist_torque": 12.0})
  assert heavy["interaction"] == pytest.approx(-4.0)  # the force, 3× its budget, dominates
  with pytest.raises(ValueError, match="interaction_torque"):
    RewardConfig(interaction_torque=-1.0)
  # Penalties rise steeply near the limit: half-way costs far less than the last tenth.
  # The opening counts up to the open angle: a door thrown on past it earns nothing more.
  assert rewards.terms(**{**kw, "angle": 1.7, "prev_angle": 1.4, "open_angle": 1.5})[
      "opening"] == pytest.approx(0.1)
  assert rewards.terms(**{**kw, "angle": 1.7, "prev_angle": 1.6, "open_angle": 1.5})["opening"] == 0
  half = rewards.terms(**{**kw, "joint_pos": jnp.full(3, 1.0)})["joint_limit"]
  near = rewards.terms(**{**kw, "joint_pos": jnp.full(3, 1.8)})["joint_limit"]
  assert abs(half) < 0.01 < abs(near)
  assert rewards.total(t, cfg) < 0


def test_the_joint_acceleration_term_charges_a_jolt_more_than_the_same_change_spread_out():
  cfg = RewardConfig()
  kw = _calm_step(cfg)
  def cost(acc):
    return float(rewards.terms(**kw, joint_acc=jnp.asarray(acc, jnp.float32))["joint_acceleration"])
  a = JOINT_ACCELERATION_SCALE  # APF's own ramp
  assert rewards.terms(**kw)["joint_acceleration"] == 0  # no measurement, no charge
  assert cost(jnp.zeros(7)) == 0
  # One joint at the scale, the rest still: 1/7; its sign does not matter.
  assert cost([a, 0, 0, 0, 0, 0, 0]) == pytest.approx(-1 / 7)
  assert cost([-a, 0, 0, 0, 0, 0, 0]) == pytest.approx(-1 / 7)
  # A start in one period costs twice what the same start over two periods does, summed.
  jolt, spread = cost(jnp.full(7, 0.6 * a)), 2 * cost(jnp.full(7, 0.3 * a))
  assert jolt == pytest.approx(2 * spread) and jolt < spread < 0
  assert cost(jnp.full(7, 100 * a)) == -1  # capped: a blown-up world costs no more than −1
  with pytest.raises(ValueError, match="joint_acceleration"):
    RewardConfig(joint_acceleration=-1.0)


def test_passing_potential_rewards_progress_and_alignment():
  cfg = RewardConfig()
  far = rewards.pass_potential(jnp.asarray([-1.0, 0.0, 0.0]), cfg)
  near = rewards.pass_potential(jnp.asarray([0.5, 0.0, 0.0]), cfg)
  turned = rewards.pass_potential(jnp.asarray([0.5, 0.0, 0.5]), cfg)
  assert near > far and near > turned


def test_nonfinite_world_is_reset_not_spread(env, fns, first):
  _, step = fns
  s0, _, _ = first
  bad = s0.pipeline_state.replace(qvel=s0.pipeline_state.qvel.at[1].set(jnp.nan))
  s1 = step(s0.replace(pipeline_state=bad), jnp.zeros((N, 9)))
  assert float(s1.done[1]) == 1.0 and float(s1.metrics["nonfinite"][1]) == 1.0
  assert float(s1.metrics["nonfinite"][0]) == 0.0 and float(s1.done[0]) == 0.0
  assert _finite(s1.obs) and _finite(s1.reward)


@pytest.mark.parametrize("overrides, match", [
    ({"doors.width_range": (-1.0, 1.0)}, "doors.width_range"),
    ({"doors": {"width_range": (1.4, 0.8)}}, "doors.width_range"),
    ({"doors.yaw_range": (-4.0, 0.0)}, "yaw"),
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
    ({"reward.opening": -1.0}, "reward weight"),
    ({"reward.bogus": 1.0}, r"unknown key\(s\) \['reward.bogus'\]"),
    ({"control_dt": 0.015}, "control_dt"),
    ({"opening": "sideways"}, "unknown opening"),
    ({"action.wrist_guard": "yes"}, r"action\.wrist_guard must be True or False"),
    ({"observation.door_signs": 1}, r"observation\.door_signs must be True or False"),
    ({"action.speed": "fast"}, r"action\.speed must be a number"),
    ({"action.speed": 1.5}, r"action\.speed 1.5 must lie in \(0, 1\]"),
    ({"action": {"space": "cartesian"}}, r"unknown action\.space 'cartesian'"),
    ({"episode.steps": 0}, r"episode\.steps 0 must be >= 1"),
    ({"observation.lidar_rays_per_sector": 0}, "lidar_rays_per_sector must be >= 1"),
    ({"reward.interaction": "a"}, "interaction must be a number"),
    ({"episode.pull_handover_angle": 2.0}, "pull_handover_angle"),
    ({"episode.pull_handover_angle": -0.1}, "pull_handover_angle"),
    ({"episode.success_width": 0.8}, r"success_width 0.8 must lie in \(0, min width 0.75\)"),
    ({"episode.hold_time": 0.3}, "whole number of control periods"),
    ({"doors.dynamics": "oak"}, "unknown door dynamics 'oak'"),
    ({"action.sped": 1.0}, r"unknown key\(s\) \['action.sped'\]: action has space, speed"),
])
def test_bad_overrides_raise_before_compiling(overrides, match):
  with pytest.raises(ValueError, match=match):
    envs.registry.config("door_push_ccw", **overrides)


def test_unknown_env_name():
  with pytest.raises(ValueError, match="unknown environment"):
    envs.make("door_sliding")
  assert envs.names() == sorted(["door_any", "door_pull_ccw", "door_pull_cw", "door_push_ccw",
                                 "door_push_cw"])


# ---------------------------------------------------------------- the grasp force
_WORLD_FIELDS = ("body_pos", "body_ipos", "body_mass", "body_inertia", "geom_pos", "geom_size",
                 "site_pos", "jnt_axis", "eq_data")


@pytest.fixture(scope="module")
def pushed(fns):
  """Standing still for a step, and driving the base into the door for three."""
  reset, step = fns
  s0 = reset(jax.random.split(jax.random.PRNGKey(2), N))
  rest = step(s0, jnp.zeros((N, 9)))
  s = s0
  for _ in range(3):
    s = step(s, jnp.zeros((N, 9)).at[:, 7].set(0.8))
  return rest, s


def _first_world_in_c(env, batched):
  """The first world of ``batched``: its MJX model, state, and the env's MuJoCo C model set
  to that world's fields (changed in place)."""
  one = jax.tree.map(lambda x: x[0], batched)
  world = env._world_model(one.info["width"], one.info["psi"], one.info["relpose"])  # pylint: disable=protected-access
  m = env.mj_model
  for f in _WORLD_FIELDS:
    getattr(m, f)[:] = np.asarray(getattr(world, f))
  return one, world, m


def _c_data(m, ps):
  import mujoco
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:], d.ctrl[:] = np.asarray(ps.qpos), np.asarray(ps.qvel), np.asarray(ps.ctrl)
  mujoco.mj_forward(m, d)
  return d


def _c_wrist_reading(m, ps):
  """MuJoCo C's data for MJX state ``ps``, and its wrist force and torque sensors' reading
  in the sensor frame less the gripper's weight, as the robot interface reports them."""
  import mujoco
  flags = m.opt.disableflags
  m.opt.disableflags = flags & ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
  try:
    d = _c_data(m, ps)
  finally:
    m.opt.disableflags = flags
  ft = m.site("ft").id
  rot = d.site_xmat[ft].reshape(3, 3)
  gripper = m.body("gripper").id
  g = rot.T @ (m.opt.gravity * m.body_subtreemass[gripper])
  com = rot.T @ (d.subtree_com[gripper] - d.site_xpos[ft])
  sensor = lambda name: d.sensordata[m.sensor_adr[m.sensor(name).id]:][:3].copy()
  return d, sensor("wrist_force") + g, sensor("wrist_torque") + np.cross(com, g)


def test_weld_rows_carry_the_grasp_force_mujoco_c_computes(env, pushed):
  from mujoco import mjx
  import mujoco
  from envs.door_env import grasp_force_rows
  one, world, m = _first_world_in_c(env, pushed[1])
  ps = one.pipeline_state
  d = _c_data(m, ps)
  rows = grasp_force_rows(m, m.eq("grasp").id)
  assert (d.efc_type[rows] == mujoco.mjtConstraint.mjCNSTR_EQUALITY).all()
  c_force = np.linalg.norm(d.efc_force[rows])
  mjx_force = np.linalg.norm(np.asarray(
      program_cache.jit(mjx.forward)(world, ps)._impl.efc_force[rows]))  # pylint: disable=protected-access
  assert c_force > 5.0  # pushing the door loads the grasp
  assert mjx_force == pytest.approx(c_force, rel=0.05)


def test_wrist_torque_is_what_mujoco_c_torque_sensor_reads(env, pushed):
  """The weld's wrench moved to the wrist sensor equals MuJoCo C's own torque sensor there
  (less the gripper's weight, as the robot interface reports it)."""
  from mujoco import mjx
  one, world, m = _first_world_in_c(env, pushed[1])
  ps = one.pipeline_state
  d, _, torque = _c_wrist_reading(m, ps)
  c_torque = d.site_xmat[m.site("ft").id].reshape(3, 3) @ torque
  _, mjx_torque = env._grasp_wrench(program_cache.jit(mjx.forward)(world, ps))  # pylint: disable=protected-access
  assert np.linalg.norm(c_torque) > 2.0  # pushing the door loads the wrist
  np.testing.assert_allclose(np.asarray(mjx_torque), c_torque,
                             atol=0.05 * np.linalg.norm(c_torque))
  # The metric is the peak over the period's substeps: at least the end state's.
  assert float(one.metrics["wrist_torque"]) >= 0.9 * float(np.linalg.norm(mjx_torque))


def test_env_wrist_guard_is_the_robots_guard_on_the_same_state(env, pushed):
  """The training environment's wrist guard, from MJX's state, commands what the robot's
  numpy guard commands from MuJoCo C's sensor readings of that state (soft limits lowered
  so that the pushed door's load is beyond them on every axis the guard acts on)."""
  from envs import wrist_guard
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.onboard.apf.readings import Readings
  from mjxdoor.onboard.apf.rl_guard import PolicyGuard
  from mjxdoor.onboard.apf.task import limit_acceleration
  cfg = APFConfig().with_changes({"guard.rl_guard_force": 2.0, "guard.rl_guard_torque": 0.3})
  guarded = envs.make("door_push_ccw", action={"wrist_guard": True})
  guarded._guard = wrist_guard.GuardParams.of(cfg)  # pylint: disable=protected-access
  one, world, m = _first_world_in_c(env, pushed[1])
  ps = one.pipeline_state
  ids = env._ids  # pylint: disable=protected-access
  d, force, torque = _c_wrist_reading(m, ps)
  assert np.linalg.norm(force) > 5.0 and np.linalg.norm(torque) > 2.0
  r = Readings(q=d.qpos[ids.arm_qpos], qd=d.qvel[ids.arm_dof], effort=np.zeros(7),
               force=force, torque=torque, base_pose=d.qpos[ids.base_qpos],
               base_vel=d.qvel[ids.base_dof])
  cmd = np.array([0.3, -0.2, 0.1, 0.25, -0.1, 0.2, 0.05, 0.8, 0.6])
  want_qd, want_v, want_w = PolicyGuard(cfg)(r, cmd[:7], cmd[7], cmd[8])
  ramp = cfg.guard.rl_guard_acceleration * cfg.control_dt
  want_qd = limit_acceleration(np.zeros(7), want_qd, ramp)
  info = {"guard_integral": jnp.zeros(6), "arm_sent": jnp.zeros(7)}
  got, memory = program_cache.jit(lambda ps, c: guarded._guarded(world, ps, c, info))(  # pylint: disable=protected-access
      ps, jnp.asarray(cmd, jnp.float32))
  np.testing.assert_allclose(np.asarray(got[:7]), want_qd, rtol=0.05,
                             atol=0.05 * np.abs(want_qd).max())
  np.testing.assert_allclose(np.asarray(got[7:]), [want_v, want_w], rtol=0.05, atol=1e-3)
  assert np.abs(np.asarray(memory["guard_integral"])).max() > 0  # the excess was integrated
  np.testing.assert_allclose(np.asarray(memory["arm_sent"]), np.asarray(got[:7]))


def test_the_observed_wrench_is_what_the_robot_reads_from_its_sensor(pushed):
  """``env.observation.wrench`` appends the hand's external wrench after the 53 readings (and
  before the door signs); on a pushed door it equals what the robot derives from MuJoCo C's
  F/T sensor for the same state (``apf.readings.hand_state``), the input its policy gets."""
  from mjxdoor.onboard.apf.readings import Readings, hand_state
  wenv = envs.make("door_push_ccw", observation={"wrench": True, "door_signs": True})
  assert wenv.observation_size == 53 + 6 + 2
  one, _, m = _first_world_in_c(wenv, pushed[1])
  ps, psi = one.pipeline_state, one.info["psi"]
  ids = wenv._ids  # pylint: disable=protected-access
  obs = program_cache.jit(wenv._with_extras)(one.obs[:53], ps, psi)  # pylint: disable=protected-access
  np.testing.assert_array_equal(np.asarray(obs[:53]), np.asarray(one.obs[:53]))
  np.testing.assert_array_equal(np.asarray(obs[59:]), np.asarray(psi))
  d, force, torque = _c_wrist_reading(m, ps)
  r = Readings(q=d.qpos[ids.arm_qpos], qd=d.qvel[ids.arm_dof], effort=np.zeros(7),
               force=force, torque=torque, base_pose=d.qpos[ids.base_qpos],
               base_vel=d.qvel[ids.base_dof])
  want = hand_state(r).wrench
  assert np.linalg.norm(want[:3]) > 5.0  # the base drove the hand into the door
  got = np.asarray(obs[53:59])
  np.testing.assert_allclose(got[:3], want[:3], atol=0.05 * np.linalg.norm(want[:3]))
  np.testing.assert_allclose(got[3:], want[3:], atol=0.05 * np.linalg.norm(want[3:]) + 0.05)


def test_torque_stop_ends_the_episode_unopened(pushed):
  rest, s = pushed
  limit = 0.5 * (float(rest.metrics["wrist_torque"].max()) + float(s.metrics["wrist_torque"].min()))
  # The same environment gives the interaction penalty a torque budget well below the stop.
  budget = 0.4 * limit
  stop_env = envs.make("door_push_ccw", **{"episode.torque_stop": limit,
                                            "reward.interaction_torque": budget})
  reset, step = program_cache.jit(jax.vmap(stop_env.reset)), program_cache.jit(jax.vmap(stop_env.step))
  s0 = reset(jax.random.split(jax.random.PRNGKey(2), N))
  assert not step(s0, jnp.zeros((N, 9))).done.any()
  x = s0
  for _ in range(3):
    x = step(x, jnp.zeros((N, 9)).at[:, 7].set(0.8))
    if x.done.all():
      break
  assert x.done.all() and x.metrics["force_stop"].all() and not x.info["success"].any()
  rc = stop_env.config.reward
  load = np.maximum(np.asarray(x.metrics["grasp_force"]) / rc.interaction_force,
                    np.asarray(x.metrics["wrist_torque"]) / budget)
  expected = -np.minimum(np.maximum(load - 1.0, 0.0) ** 2, rc.interaction_cap)
  assert (expected < 0).all()  # past the stop, the torque is beyond its budget
  np.testing.assert_allclose(np.asarray(x.metrics["reward/interaction"]), expected, rtol=1e-5)
  with pytest.raises(ValueError, match="episode.torque_stop"):
    envs.make("door_push_ccw", **{"episode.torque_stop": -1.0})


def test_a_collision_after_the_door_counts_open_revokes_the_success_only_when_asked():
  """``episode.collision_revokes_success``: the base driven on at full speed opens the ajar
  door (a success by a tiny ``success_width``) and then strikes it; the paper's criterion keeps
  that success, the pipeline's takes it back, and the ``opened`` metric still sums to it."""
  act = jnp.zeros(9).at[7].set(1.0)
  for revokes in (False, True):
    env = envs.make("door_push_ccw",
                    doors={"initial_angle_range": (0.2, 0.2), "dynamics": "fixed"},
                    episode={"success_width": 0.05, "collision_revokes_success": revokes,
                             # (full speed passes the monitor's 90 N)
                             "force_stop": 0.0, "torque_stop": 0.0})

    def roll(key, env=env):
      def body(s, _):
        s = env.step(s, act)
        return s, jnp.stack([s.metrics["success"], s.metrics["collision"], s.metrics["opened"]])
      s0 = env.reset_to(key, 0.9, 0.0, jnp.asarray([1.0, 1.0]), angle=0.2)
      return jax.lax.scan(body, s0, None, length=6)[1]  # (the base ramps up at 2.5 m/s²)
    success, collision, opened = np.asarray(program_cache.jit(roll)(jax.random.PRNGKey(0))).T
    first_hit = int(np.argmax(collision))
    assert first_hit > 0 and collision[first_hit] == 1 and success[first_hit - 1] == 1  # opened, then struck
    assert success[first_hit] == (0.0 if revokes else 1.0)
    assert opened[:first_hit + 1].sum() == success[first_hit]
  with pytest.raises(ValueError, match="collision_revokes_success"):
    envs.make("door_push_ccw", **{"episode.collision_revokes_success": "yes"})


def test_mixed_handles_match_their_own_models():
  """``handle="any"``: one model for all three types, each world behaving as its own type's
  model does (lever and knob exactly; the bar, whose joint is locked rather than absent,
  within 20 %) under the same push and twist."""
  mixed = envs.make("door_push_ccw", handle="any")
  assert [h.value for h in mixed.config.handles] == ["lever", "knob", "bar"]
  # (That resets draw every type is checked on the hand-over starts, tests/test_handover.py.)
  act = jnp.zeros(9).at[7].set(0.5).at[5].set(0.6).at[0].set(0.3)

  def rollout(env, **kw):
    s = env.reset_to(jax.random.PRNGKey(0), 0.9, 0.1, jnp.asarray([1.0, 1.0]), **kw)

    def body(s, _):
      s = env.step(s, act)
      return s, jnp.stack([s.metrics["wrist_torque"], s.metrics["grasp_force"],
                           s.metrics["door_angle"]])
    return jax.lax.scan(body, s, None, length=4)[1]

  in_mixed = program_cache.jit(lambda h: rollout(mixed, handle=h))
  for index, name, rtol in ((1, "knob", 0.01), (2, "bar", 0.2)):
    own = np.asarray(program_cache.jit(lambda: rollout(envs.make("door_push_ccw", handle=name)))())
    got = np.asarray(in_mixed(index))
    np.testing.assert_allclose(got[:, :2], own[:, :2], rtol=rtol, err_msg=name)
    np.testing.assert_allclose(got[:, 2], own[:, 2], atol=0.01, err_msg=name)
  # The types differ where it matters: the rigid bar passes far more twist to the wrist.
  assert float(in_mixed(2)[0, 0]) > 2.0 * float(in_mixed(1)[0, 0])
  with pytest.raises(ValueError, match="'any'"):
    envs.make("door_push_ccw", handle="doorknob")


def test_evaluation_worlds_cycle_through_the_handle_types():
  from agents.evaluate import episode_handles
  np.testing.assert_array_equal(episode_handles(2, 3, 3), [0, 1, 2, 0, 1, 2])
  np.testing.assert_array_equal(episode_handles(2, 4, 3), [0, 1, 2, 0, 0, 1, 2, 0])
  np.testing.assert_array_equal(episode_handles(3, 2, 1), np.zeros(6))


def test_interaction_term_follows_the_peak_grasp_force(env, pushed):
  ref = env.config.reward.interaction_force
  for state in pushed:
    f = np.asarray(state.metrics["grasp_force"])
    cap = env.config.reward.interaction_cap
    expected = -np.minimum(np.maximum(f / ref - 1.0, 0.0) ** 2, cap)
    np.testing.assert_allclose(np.asarray(state.metrics["reward/interaction"]), expected,
                               rtol=1e-5)
  rest, s = pushed
  # Standing still the grasp carries little; driving the base into the door, far more.
  assert float(rest.metrics["grasp_force"].max()) < 0.5 * float(s.metrics["grasp_force"].min())


def test_interaction_force_must_be_positive():
  with pytest.raises(ValueError, match="interaction_force"):
    envs.make("door_push_ccw", **{"reward.interaction_force": 0.0})
  with pytest.raises(ValueError, match="interaction_cap"):
    envs.make("door_push_ccw", **{"reward.interaction_cap": -1.0})


def test_force_stop_ends_the_episode_unopened(pushed):
  rest, s = pushed
  # A stop between the force of standing still and that of driving into the door.
  limit = 0.5 * (float(rest.metrics["grasp_force"].max()) + float(s.metrics["grasp_force"].min()))
  stop_env = envs.make("door_push_ccw", episode={"force_stop": limit})
  reset, step = program_cache.jit(jax.vmap(stop_env.reset)), program_cache.jit(jax.vmap(stop_env.step))
  s0 = reset(jax.random.split(jax.random.PRNGKey(2), N))  # the ``pushed`` fixture's worlds
  still = step(s0, jnp.zeros((N, 9)))
  assert not still.done.any() and not still.metrics["force_stop"].any()
  drive = jnp.zeros((N, 9)).at[:, 7].set(0.8)
  x = s0
  for _ in range(3):
    x = step(x, drive)
    if x.done.all():
      break
  assert x.done.all() and x.metrics["force_stop"].all()
  assert not x.info["truncation"].any() and not x.info["success"].any()
  np.testing.assert_array_equal(np.asarray(x.metrics["reward/safety_stop"]), -1.0)
  # The paper's setup never stops: the same pushes in the default environment did not end.
  assert not s.metrics["force_stop"].any() and not s.done.any()
  # The stop is a fault whenever it comes: a door already counted open (past the success
  # width, short of the open angle) fails, and the ``opened`` metric sums to that.
  x = s0.replace(info={**s0.info, "success": jnp.ones(N, bool)})
  for _ in range(3):
    x = step(x, drive)
    if x.done.all():
      break
  assert x.done.all() and x.metrics["force_stop"].all() and not x.info["success"].any()
  np.testing.assert_array_equal(np.asarray(x.metrics["opened"]), -1.0)


def test_the_opened_door_is_held_still_before_the_episode_ends(fns, env):
  """Past the open angle the policy's commands end: whatever it asks, the drivers ramp the
  joints and the base to rest, and the episode ends ``hold_steps`` periods later."""
  reset, step = fns
  s = step(reset(jax.random.split(jax.random.PRNGKey(2), N)), jnp.zeros((N, 9)).at[:, 7].set(0.8))
  assert float(np.abs(np.asarray(s.info["sent"][:, 7])).min()) > 0.1  # the base under way
  s = s.replace(info={**s.info, "hold": jnp.ones(N, jnp.int32)})  # as if it reached the angle
  assert env.config.hold_steps == 3
  for periods in range(2, 5):
    before = np.abs(np.asarray(s.info["sent"]))
    s = step(s, jnp.ones((N, 9)))
    np.testing.assert_array_equal(np.asarray(s.info["hold"]), periods)
    assert bool((s.done > 0).all()) == (periods > env.config.hold_steps)
    assert (np.abs(np.asarray(s.info["sent"])) <= before + 1e-6).all()  # never towards the ask
  np.testing.assert_allclose(np.asarray(s.info["sent"]), 0.0, atol=1e-6)
  with pytest.raises(ValueError, match="hold_time"):
    envs.make("door_push_ccw", episode={"hold_time": 0.3})


def test_force_stop_must_not_be_negative():
  with pytest.raises(ValueError, match="episode.force_stop"):
    envs.make("door_push_ccw", episode={"force_stop": -1.0})


def test_opening_weights_set_how_often_each_type_is_drawn():
  from envs.door_env import draw_opening
  keys = jax.random.split(jax.random.PRNGKey(0), 20000)
  draw = jax.jit(jax.vmap(lambda k, w=(1.0, 1.0, 2.0, 2.0): draw_opening(k, 4, w)))
  share = np.bincount(np.asarray(draw(keys)), minlength=4) / len(keys)
  np.testing.assert_allclose(share, [1 / 6, 1 / 6, 1 / 3, 1 / 3], atol=0.015)
  never = jax.vmap(lambda k: draw_opening(k, 4, (1.0, 0.0, 0.0, 1.0)))(keys[:2000])
  assert set(np.unique(np.asarray(never))) == {0, 3}
  uniform = np.bincount(np.asarray(jax.vmap(lambda k: draw_opening(k, 4))(keys)), minlength=4)
  np.testing.assert_allclose(uniform / len(keys), 0.25, atol=0.015)
  cfg = envs.registry.config("door_any", **{"doors.opening_weights": [1, 1, 2, 2]})
  assert cfg.doors.opening_weights == (1, 1, 2, 2)
  for bad in ([1, 1, 2], [1, -1, 1, 1], [0, 0, 0, 0]):
    with pytest.raises(ValueError, match="doors.opening_weights"):
      envs.registry.config("door_any", **{"doors.opening_weights": bad})
  with pytest.raises(ValueError, match="doors.opening_weights"):
    envs.registry.config("door_pull_cw", **{"doors.opening_weights": [1, 1]})
