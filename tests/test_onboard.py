"""Export to numpy and the onboard runtime: numpy-only import, validation, parity with flax."""
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from agents.checkpoint import Checkpointer
from agents.sac import runner
from agents.sac.train import Trainer
from mjxdoor import experiment, export
from mjxdoor import robot_spec as rs
from mjxdoor.onboard import (Policy, PolicyContract, PolicyFileError, build_observation, layout,
                             npzfile)
from mjxdoor.onboard.policy import SCHEMA_VERSION
from mjxdoor import program_cache
from tests.test_pipeline import TINY_TRAIN  # the trainer of `mjxdoor run`'s test: one program

BLOCKED = ("jax", "jaxlib", "flax", "brax", "mujoco", "optax", "orbax")


def test_onboard_imports_with_numpy_alone():
  code = (
      "import sys\n"
      f"BLOCKED = {BLOCKED!r}\n"
      "class Block:\n"
      "  def find_spec(self, name, path=None, target=None):\n"
      "    if name.split('.')[0] in BLOCKED: raise ImportError('blocked: ' + name)\n"
      "sys.meta_path.insert(0, Block())\n"
      "import importlib, pkgutil\n"
      "import mjxdoor.onboard as o\n"
      "for mod in pkgutil.walk_packages(o.__path__, 'mjxdoor.onboard.'):\n"
      "  importlib.import_module(mod.name)  # every module the robot may load\n"
      "from mjxdoor.onboard import bench, handle_detection\n"
      "p = bench.random_policy()\n"
      "print(p.act(bench.build_observation(**bench._readings(__import__('numpy').random.default_rng(0)))).shape)\n"
      "print(sorted(m for m in sys.modules if m.split('.')[0] in BLOCKED))\n")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.splitlines() == ["(9,)", "[]"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
  """A door-env run directory with one checkpoint (no training step needed), exported."""
  run = tmp_path_factory.mktemp("run")
  cfg = experiment.load("smoke_cpu", TINY_TRAIN)
  (run / "config.toml").write_text(experiment.dumps(cfg))
  trainer = Trainer(cfg.make_env(), cfg.sac, cfg.train)
  ts = trainer.init(jax.random.PRNGKey(0))
  # Give the normaliser real statistics so the parity check covers it.
  obs = jax.random.normal(jax.random.PRNGKey(1), (256, layout.OBS_SIZE)) * 3 + 1
  ts = ts.replace(normalizer=ts.normalizer.update(obs))
  ckpt = Checkpointer(run / "checkpoints")
  ckpt.save(100, ts)
  ckpt.close()
  path = runner.export_checkpoint(run)
  return path, trainer, ts


def test_the_policy_a_run_writes_equals_the_export_of_its_checkpoint(exported, tmp_path):
  path, trainer, ts = exported
  cfg = experiment.load(str(path.parent / "config.toml"))
  direct = export.write_run_policy(path.parent, ts.policy_params, ts.normalizer, cfg,
                                   trainer.env.config, 100, out=tmp_path / "direct.npz")
  with np.load(path) as a, np.load(direct) as b:
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
      if k != "metadata":
        np.testing.assert_array_equal(a[k], b[k])
  # One network, one record: the files differ only in when they were written.
  when = lambda p: {**Policy.load(p).metadata, "checksum": None,
                    "provenance": {**Policy.load(p).metadata["provenance"], "date": None}}
  assert when(direct) == when(path)


def test_export_round_trip_and_parity_with_flax(exported):
  path, trainer, ts = exported
  policy = Policy.load(path)
  meta = policy.metadata
  assert meta["schema_version"] == SCHEMA_VERSION == 2
  assert meta["layers"] == ["hidden_0", "hidden_1", "mean"]
  assert meta["contract"]["observation"]["size"] == 53
  assert meta["provenance"]["checkpoint_step"] == 100
  assert [f["name"] for f in meta["contract"]["observation"]["fields"]] == [
      n for n, _ in layout.OBSERVATION_FIELDS]
  assert policy.contract == experiment.load("smoke_cpu").make_env().config.policy_contract()
  obs = np.asarray(jax.random.normal(jax.random.PRNGKey(2), (64, 53)) * 2 + 1)
  flax_actions = np.asarray(trainer.policy_fn(ts)(jnp.asarray(obs)))
  np.testing.assert_allclose(policy.act_batch(obs), flax_actions, atol=1e-5)
  np.testing.assert_allclose(policy.act(obs[0]), flax_actions[0], atol=1e-5)
  # And on observations from the environment itself.
  env_obs = np.asarray(ts.env_state.obs)
  np.testing.assert_allclose(policy.act_batch(env_obs),
                             np.asarray(trainer.policy_fn(ts)(jnp.asarray(env_obs))), atol=1e-5)


def _rewrite(path, out, change, resign=True):
  """``path`` changed by ``change(arrays)`` (the metadata among them, as its JSON string),
  written to ``out``: signed anew as export would, or with ``resign=False`` as tampering."""
  with np.load(path, allow_pickle=False) as f:
    arrays = {k: f[k] for k in f.files}
  change(arrays)
  if resign:
    meta = json.loads(str(arrays.pop("metadata")))
    arrays["metadata"] = np.asarray(json.dumps(npzfile.sign(meta, arrays)))
  np.savez(out, **arrays)
  return out


def test_malformed_policy_files_are_refused(exported, tmp_path):
  path = exported[0]
  data = path.read_bytes()
  (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
  with pytest.raises(PolicyFileError, match="not a readable .npz policy file: damaged or truncated"):
    Policy.load(tmp_path / "truncated.npz")

  def tamper(a):
    a["hidden_0_bias"] = a["hidden_0_bias"] + 1
  with pytest.raises(PolicyFileError, match="checksum"):
    Policy.load(_rewrite(path, tmp_path / "tampered.npz", tamper, resign=False))

  def version(a):
    meta = json.loads(str(a["metadata"]))
    meta["schema_version"] = 99
    a["metadata"] = np.asarray(json.dumps(meta))
  with pytest.raises(PolicyFileError, match="schema version"):
    Policy.load(_rewrite(path, tmp_path / "v99.npz", version))

  def nan_weights(a):
    a["mean_bias"] = a["mean_bias"] * np.nan
    # signed anew by _rewrite: the file is whole, its values are not
  with pytest.raises(PolicyFileError, match="non-finite"):
    Policy.load(_rewrite(path, tmp_path / "nan.npz", nan_weights))


def test_non_finite_readings_are_refused_by_name(exported):
  policy = Policy.load(exported[0])
  obs = np.zeros(53)
  obs[layout.OBS_SLICES["lidar"].start + 4] = np.nan
  with pytest.raises(ValueError, match=r"lidar\[4\]"):
    policy.act(obs)
  with pytest.raises(ValueError, match="shape"):
    policy.act(np.zeros(52))
  with pytest.raises(ValueError, match="joint_vel"):
    build_observation(joint_pos=np.zeros(7), joint_vel=[np.inf] + [0] * 6, joint_effort=np.zeros(7),
                      ee_pos_base=np.zeros(3), ee_rot_base=np.eye(3), lidar_ranges=np.ones(4),
                      lidar_angles=np.zeros(4), base_pose_door=np.zeros(3), base_vel_door=np.zeros(3))


def test_observation_builder_equals_the_environment_on_the_same_states():
  """The robot's observation builder, given each world's readings, gives the environment's
  observation; the LiDAR's noise is the environment's own draw for that step. (The shipped
  environment and the worlds of tests/test_env.py: their programs are compiled once.)"""
  env = envs.make("door_push_ccw")
  n = 4
  s = program_cache.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(4), n))
  before = s.info["rng"]
  s = program_cache.jit(jax.vmap(env.step))(s, jax.random.uniform(jax.random.PRNGKey(5), (n, 9), minval=-1, maxval=1))
  ids = env._ids
  lidar = layout.OBS_SLICES["lidar"]
  for i in range(n):
    w = jax.tree.map(lambda x: x[i], s)
    d, info = w.pipeline_state, w.info
    m = env._world_model(info["width"], info["psi"], info["relpose"])
    beams = np.asarray(env._lidar_beams(m, d))
    rb = np.asarray(d.xmat[ids.base_body])
    obs = build_observation(
        joint_pos=np.asarray(d.qpos[ids.arm_qpos]), joint_vel=np.asarray(d.qvel[ids.arm_dof]),
        joint_effort=np.asarray(d.actuator_force[ids.arm_act] + d.qfrc_gravcomp[ids.arm_dof]),
        ee_pos_base=rb.T @ np.asarray(d.site_xpos[ids.ee_site] - d.xpos[ids.base_body]),
        ee_rot_base=rb.T @ np.asarray(d.site_xmat[ids.ee_site]),
        lidar_ranges=np.where(beams < 0, np.inf, beams), lidar_angles=env._beam_angles,
        base_pose_door=np.asarray(d.qpos[ids.base_qpos]), base_vel_door=np.asarray(d.qvel[ids.base_dof]))
    # The step's noise: its key is split from the world's key before the step.
    key = jax.random.split(before[i])[1]
    noise = env.config.observation.lidar_noise_std * np.asarray(
        jax.random.normal(key, obs[lidar].shape))
    assert np.abs(noise).max() > 0.01  # the noise is there, and reproduced below
    obs[lidar] = np.clip(obs[lidar] + noise, 0.0, rs.LIDAR_MAX_RANGE)
    np.testing.assert_allclose(obs, np.asarray(w.obs), atol=2e-5)


def test_sim2sim_compares_mjx_and_c_cell_by_cell(exported):
  from mjxdoor.benchmark import sim2sim
  r = sim2sim.measure(exported[0], widths=(0.9,), yaws=(0.1,), episodes=1, episode_steps=4)
  assert r["width"] == [pytest.approx(0.9)] and r["yaw"] == [pytest.approx(0.1)]
  assert len(r["mjx_success"]) == len(r["c_success"]) == 1
  assert 0.0 <= r["max_cell_gap"] <= 1.0 and "MuJoCo C" in sim2sim.report(r)


def test_jax_twin_of_the_exported_policy_matches_numpy(exported):
  from mjxdoor.benchmark import sim2sim
  policy = Policy.load(exported[0])
  obs = np.asarray(jax.random.normal(jax.random.PRNGKey(8), (16, 53)) * 3)
  np.testing.assert_allclose(np.asarray(sim2sim.jax_act(policy)(None, jnp.asarray(obs))),
                             policy.act_batch(obs), atol=1e-5)


def test_a_policy_told_the_door_signs_exports_and_needs_them(tmp_path):
  run = tmp_path / "run"
  run.mkdir()
  cfg = experiment.load("smoke_cpu", TINY_TRAIN + ["env.observation.door_signs=true"])
  (run / "config.toml").write_text(experiment.dumps(cfg))
  env = cfg.make_env()
  assert env.observation_size == layout.OBS_SIZE_WITH_SIGNS
  trainer = Trainer(env, cfg.sac, cfg.train)
  ts = trainer.init(jax.random.PRNGKey(0))
  env_obs = np.asarray(ts.env_state.obs)
  psi = np.asarray(ts.env_state.info["psi"])
  np.testing.assert_array_equal(env_obs[:, layout.OBS_SIZE:], psi)  # the signs come last
  ckpt = Checkpointer(run / "checkpoints")
  ckpt.save(1, ts)
  ckpt.close()
  policy = Policy.load(runner.export_checkpoint(run))
  assert policy.contract.observe_door_signs and policy.contract.observation_size == 55
  assert policy.metadata["contract"]["observation"]["fields"][-1]["name"] == layout.DOOR_SIGNS_FIELD
  flax_actions = np.asarray(trainer.policy_fn(ts)(jnp.asarray(env_obs)))
  np.testing.assert_allclose(policy.act_batch(env_obs[:, :53], psi), flax_actions, atol=1e-5)
  np.testing.assert_allclose(policy.act(env_obs[0, :53], psi[0]), flax_actions[0], atol=1e-5)
  with pytest.raises(ValueError, match="door_signs"):
    policy.act(env_obs[0, :53])
  with pytest.raises(ValueError, match="±1"):
    policy.act(env_obs[0, :53], (0.5, 1.0))


def test_a_policy_that_observes_the_wrench_grows_from_one_that_did_not(tmp_path):
  """A run with ``env.observation.wrench`` warm-started from one without it starts as that run's
  networks (the new inputs' first-layer weights are zero, their normaliser at the typical
  wrench scale); exported, the policy needs the wrench, refuses a non-finite one by name, and
  acts as the flax policy on the same 61 inputs."""
  from agents.checkpoint import saved_leaves
  base = TINY_TRAIN + ["env.observation.door_signs=true"]
  old_cfg = experiment.load("smoke_cpu", base)
  old_run = tmp_path / "old"
  old_run.mkdir()
  (old_run / "config.toml").write_text(experiment.dumps(old_cfg))
  old_env = old_cfg.make_env()
  old_trainer = Trainer(old_env, old_cfg.sac, old_cfg.train)
  old_ts = old_trainer.init(jax.random.PRNGKey(0))
  seen = jax.random.normal(jax.random.PRNGKey(3), (16, 55)) * 2 + 1
  old_ts = old_ts.replace(normalizer=old_ts.normalizer.update(seen))  # as after training
  ckpt = Checkpointer(old_run / "checkpoints")
  ckpt.save(1, old_ts)
  ckpt.close()

  cfg = experiment.load("smoke_cpu", base + ["env.observation.wrench=true"])
  run = tmp_path / "new"
  run.mkdir()
  (run / "config.toml").write_text(experiment.dumps(cfg))
  env = cfg.make_env()
  assert env.observation_size == 61
  trainer = Trainer(env, cfg.sac, cfg.train)
  fresh = trainer.init(jax.random.PRNGKey(1))
  with pytest.raises(ValueError, match="does not fit"):
    runner.warm_start(fresh, old_run, *saved_leaves(old_run / "checkpoints"))
  assert runner.grown_inputs(env, old_run) == 6
  with pytest.raises(ValueError, match=r"env\.observation\.wrench"):
    runner.grown_inputs(old_env, run)
  ts = runner.warm_start(fresh, old_run, *saved_leaves(old_run / "checkpoints"), grown=6)
  obs = np.asarray(fresh.env_state.obs)
  wrench = obs[:, 53:59]
  assert np.all(np.isfinite(wrench)) and np.abs(wrench).max() > 0.1  # the weld holds the hand
  np.testing.assert_array_equal(obs[:, 59:], np.asarray(fresh.env_state.info["psi"]))
  without = np.concatenate([obs[:, :53], obs[:, 59:]], 1)
  np.testing.assert_allclose(np.asarray(trainer.policy_fn(ts)(jnp.asarray(obs))),
                             np.asarray(old_trainer.policy_fn(old_ts)(jnp.asarray(without))),
                             atol=1e-6)
  np.testing.assert_allclose(np.asarray(ts.normalizer.std[53:59]), layout.WRENCH_TYPICAL_SCALE,
                             rtol=1e-4)
  np.testing.assert_allclose(np.asarray(ts.normalizer.mean[:53]),
                             np.asarray(old_ts.normalizer.mean[:53]))

  ckpt = Checkpointer(run / "checkpoints")
  ckpt.save(1, ts)
  ckpt.close()
  policy_path = runner.export_checkpoint(run)
  policy = Policy.load(policy_path)
  assert policy.contract.observe_wrench and policy.contract.observe_door_signs
  assert [f["name"] for f in policy.metadata["contract"]["observation"]["fields"]][-2:] == [
      layout.WRENCH_FIELD, layout.DOOR_SIGNS_FIELD]
  psi = obs[:, 59:]
  flax_actions = np.asarray(trainer.policy_fn(ts)(jnp.asarray(obs)))
  np.testing.assert_allclose(policy.act_batch(obs[:, :53], psi, wrench), flax_actions, atol=1e-5)
  np.testing.assert_allclose(policy.act(obs[0, :53], psi[0], wrench[0]), flax_actions[0],
                             atol=1e-5)
  with pytest.raises(ValueError, match="wrist wrench"):
    policy.act(obs[0, :53], psi[0])
  with pytest.raises(ValueError, match="wrist_wrench"):
    policy.act(obs[0, :53], psi[0], np.full(6, np.nan))
  assert not Policy.load(runner.export_checkpoint(old_run)).contract.observe_wrench

  def swap_extras(arrays):  # the wrench and the door signs named in the wrong order
    meta = json.loads(str(arrays["metadata"]))
    fields = meta["contract"]["observation"]["fields"]
    fields[-2]["name"], fields[-1]["name"] = fields[-1]["name"], fields[-2]["name"]
    arrays["metadata"] = np.asarray(json.dumps(meta))
  with pytest.raises(PolicyFileError, match="not the robot's layout"):
    Policy.load(_rewrite(policy_path, tmp_path / "swapped.npz", swap_extras))
  # On the robot: the latency benchmark, the episode runner and the task's RL ST4 hand it
  # the sensor's wrench.
  from mjxdoor.onboard import bench
  assert bench.measure(policy_path, calls=5)["act_p50_us"] > 0
  from mjxdoor.onboard.apf import readings, task
  from mjxdoor.sim import run_policy
  from mjxdoor.sim.robot import SimRobot
  assert run_policy.run_episode(policy, 0.9, 0.0, "push_ccw", steps=2).steps == 2
  robot = SimRobot.st4(0.9, 0.0, "push_ccw", "lever")
  r = readings.Readings.from_robot(robot)
  qd, v, w = task._rl_st4(policy, robot, r, (1, 1))  # pylint: disable=protected-access
  want = policy.to_physical(policy.act(run_policy.observe(robot), (1, 1),
                                       readings.hand_state(r).wrench))
  # (the task builds the hand's pose from its own arm model, the runner from the simulator's)
  np.testing.assert_allclose([*qd, v, w], want, rtol=0.05, atol=0.02)


def test_a_policy_knows_where_its_training_episodes_ended(exported, tmp_path):
  """The onboard pipeline stops commanding an RL ST4 at the door angle where the policy's
  training episodes ended, as its contract says (not the environment's record, which is for
  people); a contract that does not record it has no such angle."""
  path, _, _ = exported
  cfg = experiment.load("smoke_cpu")
  trained = cfg.make_env().config.episode.open_angle
  assert Policy.load(path).contract.open_angle == pytest.approx(trained)

  def drop_env(arrays):
    meta = json.loads(str(arrays["metadata"]))
    meta["env"] = {}
    arrays["metadata"] = np.asarray(json.dumps(meta))
  bare = _rewrite(path, tmp_path / "bare.npz", drop_env)
  assert Policy.load(bare).contract.open_angle == pytest.approx(trained)

  def no_angle(arrays):
    meta = json.loads(str(arrays["metadata"]))
    meta["contract"]["open_angle"] = None
    arrays["metadata"] = np.asarray(json.dumps(meta))
  assert Policy.load(_rewrite(path, tmp_path / "unsaid.npz", no_angle)).contract.open_angle is None


def test_a_policy_trained_to_hand_pulls_over_runs_only_where_apf_takes_them(exported, tmp_path):
  """A policy whose pull episodes ended at the hand-over angle never pulled further: the task
  refuses it without APF's hand-over, or with APF letting go later than it was trained to."""
  from mjxdoor.onboard.apf import task
  from mjxdoor.onboard.apf.config import APFConfig
  path, _, _ = exported
  assert Policy.load(path).contract.pull_handover_angle == 0.0
  alone = APFConfig().with_changes({"guard.rl_pull_handover": False})
  task.check_policy_fits(Policy.load(path), alone)  # opens alone

  def handover_at(angle):
    def change(arrays):
      meta = json.loads(str(arrays["metadata"]))
      meta["contract"]["pull_handover_angle"] = angle
      arrays["metadata"] = np.asarray(json.dumps(meta))
    return change
  handing = Policy.load(_rewrite(path, tmp_path / "handover.npz", handover_at(1.0)))
  assert handing.contract.pull_handover_angle == pytest.approx(1.0)
  task.check_policy_fits(handing, APFConfig())  # APF lets go at 0.9 rad, within its 1.0
  with pytest.raises(ValueError, match="rl_pull_handover = True"):
    task.check_policy_fits(handing, APFConfig().with_changes({"guard.rl_pull_handover": False}))
  with pytest.raises(ValueError, match="pull_release_angle 1.20"):
    task.check_policy_fits(handing, APFConfig().with_changes({"st4.pull_release_angle": 1.2}))
  # A hand-over angle the file garbles is refused by name, not read as "no hand-over".
  for bad in ("1.0", None, float("nan"), -0.5):
    with pytest.raises(PolicyFileError, match="pull_handover_angle"):
      Policy.load(_rewrite(path, tmp_path / "garbled.npz", handover_at(bad)))


def test_a_handover_policys_pull_ends_handed_over_on_the_c_robot_and_in_mjx(tmp_path):
  """The C-robot episode of a policy trained to hand pulls over ends at its hand-over angle,
  a success, as its MJX episodes do; push doors and policies without one are unchanged."""
  from mjxdoor.benchmark import sim2sim
  from mjxdoor.sim import run_policy
  shipped = "tests/fixtures/door_any_signs.npz"  # opens a 1 m Pull-CCW door alone in ~10 periods

  def handover_at(arrays):
    meta = json.loads(str(arrays["metadata"]))
    meta["env"]["config"]["pull_handover_angle"] = 0.5
    arrays["metadata"] = np.asarray(json.dumps(meta))
  handing = Policy.load(_rewrite(shipped, tmp_path / "handover.npz", handover_at))
  # (A policy trained before the safety monitor: it pulls with over 90 N, so the monitor is
  # left out here; this is about where its episode ends.)
  # (Judged where the commands end, without the hold after it: the door swings on then.)
  alone = run_policy.run_episode(Policy.load(shipped), 1.0, 0.0, "pull_ccw", steps=40, monitor=None,
                                 hold_time=0.0)
  handed = run_policy.run_episode(handing, 1.0, 0.0, "pull_ccw", steps=40, monitor=None,
                                  hold_time=0.0)
  assert alone.success and alone.final_angle > 1.2
  assert handed.success and 0.5 <= handed.final_angle < 0.9 and handed.steps < alone.steps
  assert sim2sim.policy_env_settings(handing)["episode.pull_handover_angle"] == 0.5
  assert sim2sim.policy_env_settings(Policy.load(shipped))["episode.pull_handover_angle"] == 0.0


def test_a_policy_trained_slower_commands_the_robot_as_slowly(exported, tmp_path):
  """``env.action.speed`` scales what an action of ±1 commands, in training and, through
  the file's ``scale_to_physical``, on the robot; a file that asks for more than the
  robot's velocity limits is refused by name."""
  from envs.config import ActionConfig, DoorEnvConfig
  env = experiment.load("smoke_cpu", ["env.action.speed=0.4"]).make_env()
  np.testing.assert_allclose(np.asarray(env._action_scale), 0.4 * np.asarray(layout.ACTION_SCALE),  # pylint: disable=protected-access
                             rtol=1e-6)
  record = env.config.policy_contract().to_dict()["action"]["scale_to_physical"]
  np.testing.assert_allclose(record, 0.4 * np.asarray(layout.ACTION_SCALE))
  path = exported[0]
  assert np.allclose(Policy.load(path).to_physical(np.ones(9)), layout.ACTION_SCALE)

  def scaled(factor):
    def edit(arrays):
      meta = json.loads(str(arrays["metadata"]))
      meta["contract"]["action"]["speed"] = factor
      meta["contract"]["action"]["scale_to_physical"] = [factor * s for s in layout.ACTION_SCALE]
      arrays["metadata"] = np.asarray(json.dumps(meta))
    return edit
  slow = Policy.load(_rewrite(path, tmp_path / "slow.npz", scaled(0.4)))
  np.testing.assert_allclose(slow.to_physical(-np.ones(9)), -0.4 * np.asarray(layout.ACTION_SCALE))
  assert slow.contract.action_speed == pytest.approx(0.4)
  assert Policy.load(path).contract.action_speed == 1.0

  def uneven(arrays):
    scaled(0.4)(arrays)
    meta = json.loads(str(arrays["metadata"]))
    meta["contract"]["action"]["scale_to_physical"][0] *= 2
    arrays["metadata"] = np.asarray(json.dumps(meta))
  with pytest.raises(PolicyFileError, match="scale_to_physical .* velocity limits times speed 0.4"):
    Policy.load(_rewrite(path, tmp_path / "uneven.npz", uneven))
  with pytest.raises(PolicyFileError, match="action_speed"):
    Policy.load(_rewrite(path, tmp_path / "fast.npz", scaled(1.5)))
  with pytest.raises(ValueError, match=r"action\.speed 0.0 must lie in \(0, 1\]"):
    DoorEnvConfig(action=ActionConfig(speed=0.0))


def test_a_policy_trained_behind_the_wrist_guard_runs_behind_it_on_the_c_robot(exported, tmp_path,
                                                                             monkeypatch):
  """The file says whether its environment had ``wrist_guard``; the C robot's episode runner
  then puts the robot's guard between policy and robot, as the task does (here: the base
  held to APF's hold speeds against a policy that always asks for full speed)."""
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.sim import run_policy

  def full_speed(guarded):
    def edit(arrays):
      arrays["mean_kernel"] = np.zeros_like(arrays["mean_kernel"])
      arrays["mean_bias"] = np.full_like(arrays["mean_bias"], 5.0)  # tanh(5): every action ~1
      meta = json.loads(str(arrays["metadata"]))
      meta["contract"]["wrist_guard"] = guarded
      arrays["metadata"] = np.asarray(json.dumps(meta))
    return edit

  assert Policy.load(exported[0]).contract.wrist_guard is False
  sent = []
  original = run_policy.SimRobot.command
  monkeypatch.setattr(run_policy.SimRobot, "command",
                      lambda self, qd, v, w: (sent.append((np.array(qd), v, w)),
                                              original(self, qd, v, w))[1])
  runs = {}
  for guarded in (False, True):
    policy = Policy.load(_rewrite(exported[0], tmp_path / f"fast_{guarded}.npz", full_speed(guarded)))
    assert policy.contract.wrist_guard is guarded
    sent.clear()
    run_policy.run_episode(policy, 0.9, 0.0, steps=3)
    runs[guarded] = [s for s in sent]
  cfg = APFConfig()
  raw_v = np.array([v for _, v, _ in runs[False]])
  assert np.all(raw_v > 0.9 * layout.ACTION_SCALE[7])
  for qd, v, w in runs[True]:
    assert abs(v) <= cfg.base.base_max_v + 1e-9 and abs(w) <= cfg.base.hold_max_omega + 1e-9
  # ...and the joint commands ramped from rest: at most one period's change each period.
  step = cfg.guard.rl_guard_acceleration * cfg.control_dt
  assert np.abs(runs[True][0][0]).max() <= step + 1e-9


def test_a_hand_space_policy_file_says_so_and_the_robot_turns_it_into_joint_velocities(
    exported, tmp_path, monkeypatch):
  """``env.action.space = "hand"``: the file records the space, its fields and its scale;
  the C robot's runner sends the IK's joint velocities for the hand's twist (with the base's
  motion made up for); a file of an unknown space, or whose scale is not the hand's limits,
  is refused by name."""
  from mjxdoor.onboard import hand_action
  from mjxdoor.sim import run_policy
  record = PolicyContract(action_space=layout.HAND_ACTIONS, action_speed=0.4).to_dict()["action"]
  assert record["space"] == "hand" and [f["name"] for f in record["fields"]][:2] == [
      "hand_linear", "hand_angular"]
  np.testing.assert_allclose(record["scale_to_physical"], 0.4 * np.asarray(layout.HAND_ACTION_SCALE))

  def hand_file(action, constant=None):
    def edit(arrays):
      meta = json.loads(str(arrays["metadata"]))
      meta["contract"]["action"] = action
      if constant is not None:  # every action this constant, whatever the observation
        arrays["mean_kernel"] = np.zeros_like(arrays["mean_kernel"])
        arrays["mean_bias"] = np.arctanh(np.asarray(constant, np.float32))
      arrays["metadata"] = np.asarray(json.dumps(meta))
    return edit

  # A pure sideways hand motion, the base turning: the arm must make up for the turn.
  act = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
  policy = Policy.load(_rewrite(exported[0], tmp_path / "hand.npz", hand_file(record, act)))
  assert policy.contract.action_space == "hand"
  assert policy.contract.action_speed == pytest.approx(0.4)
  sent = []
  original = run_policy.SimRobot.command
  monkeypatch.setattr(run_policy.SimRobot, "command",
                      lambda self, qd, v, w: (sent.append((np.array(qd), v, w)),
                                              original(self, qd, v, w))[1])
  seen = []
  original_readings = run_policy.Readings.from_robot
  monkeypatch.setattr(run_policy.Readings, "from_robot",
                      staticmethod(lambda robot: seen.append(original_readings(robot)) or seen[-1]))
  run_policy.run_episode(policy, 0.9, 0.0, steps=2)
  physical = policy.to_physical(act)
  qd, v, w = sent[0]
  r = seen[0]  # the readings of the first period
  want = hand_action.joint_command(physical[:7], r.q, r.base_pose[2], physical[7], physical[8])
  np.testing.assert_allclose(qd, want, rtol=1e-5, atol=1e-7)
  assert (v, w) == pytest.approx((physical[7], physical[8]))
  assert np.abs(qd).max() > 0.05  # joint velocities, not the twist passed through

  unknown = dict(record, space="cartesian")
  with pytest.raises(PolicyFileError, match="unknown action space 'cartesian'"):
    Policy.load(_rewrite(exported[0], tmp_path / "unknown.npz", hand_file(unknown)))
  joint_scaled = dict(record, scale_to_physical=list(layout.ACTION_SCALE))
  with pytest.raises(PolicyFileError, match="hand-space velocity limits"):
    Policy.load(_rewrite(exported[0], tmp_path / "mixed.npz", hand_file(joint_scaled)))
