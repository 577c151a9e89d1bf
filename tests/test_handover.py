"""What APF's ST1–ST3 hand over to ST4, and training episodes that start from it."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjxdoor import kinematics, robot_spec as rs, scene
from mjxdoor.onboard import postures
from mjxdoor.sim import handover
from mjxdoor import program_cache

SHIPPED = postures.resolve("artifacts/handover_postures.npz")


def test_the_sequence_pauses_before_st4_in_a_posture_unlike_the_grasp_posture():
  row = handover.record_one(("pull_ccw", "knob", 1.0, 0, "renderer"))
  assert row is not None and row["opening"] == 2 and row["handle"] == 1
  # ST3 pulled the leaf ajar by its exploration travel, and stopped there.
  assert 0.03 < row["door_angle"] < 0.3
  grasp_q, _ = kinematics.grasp_posture(rs.HANDLE_HEIGHT, rs.GRASP_LATERAL_OFFSET)
  # The arm got there by velocity IK along its approach: not the episodes' grasp posture.
  assert np.abs(row["q"] - grasp_q).max() > 0.3


def test_run_task_rejects_an_unknown_subtask_to_stop_before():
  from mjxdoor.onboard.apf.task import run_task
  with pytest.raises(ValueError, match="stop_before"):
    run_task(robot=None, stop_before="ST9")


def test_the_shipped_file_covers_every_opening_and_handle_type():
  rec = postures.load(SHIPPED)
  pairs = set(zip(rec["opening"].tolist(), rec["handle"].tolist()))
  assert pairs == {(o, h) for o in range(4) for h in range(3)}
  assert ((rec["door_angle"] > 0.0) & (rec["door_angle"] < 0.5)).all()


def test_a_damaged_or_missing_file_is_refused_by_name(tmp_path):
  rec = postures.load(SHIPPED)
  path = postures.write(tmp_path / "h.npz", rec, {"note": "test"})
  np.testing.assert_array_equal(postures.load(path)["q"], rec["q"])
  with np.load(path) as f:
    arrays = dict(f)
  arrays["q"] = arrays["q"] + 0.1  # changed after writing: the checksum no longer matches
  np.savez(tmp_path / "bad.npz", **arrays)
  with pytest.raises(postures.HandoverFileError, match="checksum"):
    postures.load(tmp_path / "bad.npz")
  (tmp_path / "junk.npz").write_bytes(b"not a zip")
  with pytest.raises(postures.HandoverFileError, match="not an .npz hand-over postures file"):
    postures.load(tmp_path / "junk.npz")
  one_type = {k: v[rec["opening"] == 0] for k, v in rec.items()}
  partial = postures.write(tmp_path / "push_ccw_only.npz", one_type, {})
  with pytest.raises(ValueError, match="no hand-over posture of a push_cw door"):
    envs.make("door_any", doors={"start_postures": str(partial)})
  with pytest.raises(ValueError, match="doors.start_postures_share"):
    envs.make("door_any", doors={"start_postures": str(SHIPPED), "start_postures_share": 1.5})


def test_training_episodes_start_in_recorded_postures_of_their_own_door_and_handle_type():
  # Fixed doors: no closer pushes an ajar leaf back against the hand standing still. The
  # real-door recipe's 1.5 cm safety envelope: APF hands push knobs over inside it.
  env = envs.make("door_any", handle="any",
                  doors={"start_postures": str(SHIPPED), "start_postures_share": 0.5,
                         "initial_angle_range": (0.0, 0.2), "dynamics": "fixed"},
                  episode={"collision_clearance": 0.015})
  rec = postures.load(SHIPPED)
  names = [o.value for o in env.config.openings]
  n = 16
  s0 = program_cache.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(2), n))
  ids = env._ids  # pylint: disable=protected-access
  q = np.asarray(s0.pipeline_state.qpos[:, ids.arm_qpos])
  psi, handle = np.asarray(s0.info["psi"]), np.asarray(s0.info["handle"])
  assert set(handle.tolist()) == {0, 1, 2}  # ``handle="any"``: every type drawn
  recorded = 0
  for i in range(n):
    opening = next(k for k, o in enumerate(env.config.openings)
                   if (o.psi_x, o.psi_y) == tuple(psi[i]))
    mine = (rec["opening"] == postures.OPENINGS.index(names[opening])) & (rec["handle"] == handle[i])
    own, own_width = rec["q"][mine], rec["width"][mine]
    side_grasp, _ = kinematics.grasp_posture(rs.HANDLE_HEIGHT, -psi[i, 1] * rs.GRASP_LATERAL_OFFSET)
    if np.abs(own - q[i]).max(1).min() < 1e-5:
      recorded += 1
      # ... recorded on a door of the nearest width, where APF's base stood as it does here
      gap = np.abs(own_width - float(s0.info["width"][i]))
      assert gap[np.abs(own - q[i]).max(1).argmin()] == pytest.approx(gap.min(), abs=1e-4)
    else:  # the other share starts in the grasp posture of its latch side
      np.testing.assert_allclose(q[i], side_grasp, atol=1e-5)
  assert 3 <= recorded <= n - 3
  # Standing still, the weld holds the hand where the recorded posture put it: no pull.
  step = program_cache.jit(jax.vmap(env.step))
  still = step(s0, jnp.zeros((n, env.action_size)))
  assert float(still.metrics["grasp_force"].max()) < 3.0 and not still.done.any()
  # Every push knob recorded, at the angle ST3 left it (world 0: an evaluation grid's start).
  knob = np.nonzero((rec["opening"] <= 1) & (rec["handle"] == 1))[0][::2][:n - 1]
  signs = np.array([[1.0, 1.0], [1.0, -1.0]])[rec["opening"][knob]]
  reset_to = program_cache.jit(jax.vmap(lambda key, w, y, p, a, h, k: env.reset_to(
      key, w, y, p, angle=a, handle=h, posture=k)))
  s0 = reset_to(jax.random.split(jax.random.PRNGKey(0), n),
                jnp.asarray(np.r_[1.0, rec["width"][knob]], jnp.float32), jnp.zeros(n),
                jnp.asarray(np.r_[[[1.0, 1.0]], signs], jnp.float32),
                jnp.asarray(np.r_[0.0, rec["door_angle"][knob]], jnp.float32),
                jnp.asarray(np.r_[0, np.ones(n - 1)], jnp.int32),
                jnp.asarray(np.r_[-1, knob], jnp.int32))  # (an index mod the width's count)
  # Evaluation grids keep the paper's start: the grasp posture.
  np.testing.assert_allclose(np.asarray(s0.pipeline_state.qpos[0, ids.arm_qpos]),
                             kinematics.grasp_posture(rs.HANDLE_HEIGHT, -rs.GRASP_LATERAL_OFFSET)[0],
                             atol=1e-5)
  # A knob's fingers start inside the envelope, by the latch-side jamb. The envelope is judged,
  # not felt: standing still, nothing pushes the hand off the knob, and no collision ends the
  # episode. Only deeper than it started would be one.
  inside = np.asarray(s0.info["envelope_depth"])[1:]
  assert (inside > 0.002).mean() > 0.5 and inside.max() < 0.015
  still = step(s0, jnp.zeros((n, env.action_size)))
  assert float(still.metrics["grasp_force"].max()) < 3.0 and not still.done.any()
  assert (np.asarray(still.info["envelope_depth"]) <= np.asarray(s0.info["envelope_depth"]) + 1e-6).all()
  judged_clear = s0.replace(info={**s0.info, "envelope_depth": jnp.zeros(n)})
  struck = step(judged_clear, jnp.zeros((n, env.action_size)))
  np.testing.assert_array_equal(np.asarray(struck.metrics["collision"]) > 0,
                                np.r_[False, inside > 0])


def test_training_can_evaluate_from_the_hand_over_postures(monkeypatch):
  from agents.sac import runner
  from mjxdoor import experiment as exp
  seen = {}
  monkeypatch.setattr(runner, "make_grid_evaluator",
                      lambda *a, **kw: seen.update(kw) or "evaluator")
  cfg = exp.load("door_any_real", ["train.eval_from_start_postures=true"])
  assert runner._grid_evaluator(cfg.make_env(), None, cfg.train) == "evaluator"  # pylint: disable=protected-access
  assert seen["start_postures"] is True and len(seen["psis"]) == 4
  # Without a postures file there is nothing to start from: refused when the file loads.
  with pytest.raises(ValueError, match="eval_from_start_postures needs env.doors.start_postures"):
    exp.load("door_any_real", ["train.eval_from_start_postures=true",
                               'env.doors.start_postures=""'])


def test_training_judges_its_grid_at_contact_whatever_its_envelope(monkeypatch):
  """A training world may judge collisions early (``episode.collision_clearance``); its grid is
  judged as every benchmark judges, at contact, in an environment otherwise the same."""
  from agents.sac import runner
  from mjxdoor import experiment as exp
  seen = {}
  monkeypatch.setattr(runner, "make_grid_evaluator", lambda env, *a, **kw: seen.update(env=env))
  cfg = exp.load("paper_push_ccw")
  env = cfg.make_env()
  assert env.config.episode.collision_clearance == pytest.approx(0.015)
  runner._grid_evaluator(env, None, cfg.train)  # pylint: disable=protected-access
  judged = seen["env"]
  assert judged.config == dataclasses.replace(
      env.config, episode=dataclasses.replace(env.config.episode, collision_clearance=0.0))
  names = [judged.mj_model.geom(i).name for i in range(judged.mj_model.ngeom)]
  assert not any(n.endswith(scene.ENVELOPE_SUFFIX) for n in names)
  unchanged = envs.make("door_push_ccw")  # no envelope: the training world itself
  runner._grid_evaluator(unchanged, None, cfg.train)  # pylint: disable=protected-access
  assert seen["env"] is unchanged
