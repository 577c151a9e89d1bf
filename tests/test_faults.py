"""Fault injection: damaged or crafted files, bad readings and bad values are refused by name,
a failing command creates nothing, and a damaged checkpoint never costs the run."""
import json
import logging
import shutil

import numpy as np
import pytest

from mjxdoor import cli, robot_spec as rs
from mjxdoor.onboard import Policy, PolicyFileError, layout, npzfile
from mjxdoor.onboard.segmentation import HandleSegmenter, SegmentationFileError
from mjxdoor.onboard import postures

SHIPPED = "artifacts/door_push_ccw.npz"


def _contents(path):
  with np.load(path) as f:
    arrays = {k: f[k] for k in f.files}
  return json.loads(str(arrays.pop("metadata"))), arrays


def _save_raw(path, meta, arrays):
  """A file written as an attacker would: the arrays and metadata as given, nothing re-signed."""
  np.savez(path, metadata=np.asarray(json.dumps(meta)), **arrays)
  return path


def test_the_checksum_covers_the_metadata_as_well_as_the_arrays(tmp_path):
  meta, arrays = _contents(SHIPPED)
  assert meta["checksum_covers"] == npzfile.COVERS
  # A layer list that skips a hidden layer would compute another network: refused.
  skipped = {**meta, "layers": [meta["layers"][0], "mean"]}
  with pytest.raises(PolicyFileError, match="checksum mismatch"):
    Policy.load(_save_raw(tmp_path / "skip.npz", skipped, arrays))
  # So is any other edit of the metadata, e.g. a faster action scale.
  faster = json.loads(json.dumps(meta))
  faster["provenance"]["experiment"] = "someone else's"
  with pytest.raises(PolicyFileError, match="checksum mismatch"):
    Policy.load(_save_raw(tmp_path / "edited.npz", faster, arrays))
  # Signed properly, a network that leaves an array unused is still refused by name.
  npzfile.write(tmp_path / "unused.npz", skipped, arrays)
  with pytest.raises(PolicyFileError, match=r"arrays \['hidden_1_bias', 'hidden_1_kernel'\] "
                                            "are used by no layer"):
    Policy.load(tmp_path / "unused.npz")
  npzfile.write(tmp_path / "extra.npz", meta, {**arrays, "spare": np.zeros(3, np.float32)})
  with pytest.raises(PolicyFileError, match=r"\['spare'\] are used by no layer"):
    Policy.load(tmp_path / "extra.npz")


def test_a_file_of_the_older_container_is_refused_then_converted_never_blessed(tmp_path):
  meta, arrays = _contents(SHIPPED)
  old = {k: v for k, v in meta.items() if k not in ("checksum_covers", "checksum")}
  old["checksum"] = npzfile.array_checksum(arrays)
  _save_raw(tmp_path / "old.npz", old, arrays)
  with pytest.raises(PolicyFileError, match="older mjxdoor.*mjxdoor resign"):
    Policy.load(tmp_path / "old.npz")
  assert cli.main(["resign", str(tmp_path / "old.npz"), "--out", str(tmp_path / "new.npz")]) == 0
  new = Policy.load(tmp_path / "new.npz")
  np.testing.assert_array_equal(new.act(np.zeros(53)), Policy.load(SHIPPED).act(np.zeros(53)))
  # Nothing is overwritten, and damaged arrays are not signed anew.
  before = (tmp_path / "new.npz").read_bytes()
  assert cli.main(["resign", str(tmp_path / "old.npz"), "--out", str(tmp_path / "new.npz")]) == 2
  assert (tmp_path / "new.npz").read_bytes() == before
  _save_raw(tmp_path / "old_bad.npz", old, {**arrays, "obs_std": arrays["obs_std"] * 2})
  with pytest.raises(ValueError, match="do not match their checksum"):
    npzfile.resign(tmp_path / "old_bad.npz", tmp_path / "blessed.npz")
  assert not (tmp_path / "blessed.npz").exists()


@pytest.mark.parametrize("loader, error", [(Policy.load, PolicyFileError),
                                           (HandleSegmenter.load, SegmentationFileError),
                                           (postures.load, postures.HandoverFileError)])
def test_files_that_are_not_npz_files_say_so_and_never_suggest_pickle(tmp_path, loader, error):
  (tmp_path / "random.npz").write_bytes(np.random.default_rng(0).bytes(4096))
  (tmp_path / "text.npz").write_text("hidden_0_kernel = [[1, 2], [3, 4]]\n")
  np.savez(tmp_path / "pickled.npz", metadata=np.asarray([{"format": "x"}], dtype=object))
  _, arrays = _contents(SHIPPED)
  np.savez(tmp_path / "bare.npz", **arrays)  # arrays without the metadata record
  cases = {"random.npz": "not an .npz .* file \\(not a zip archive",
           "text.npz": "not an .npz .* file \\(not a zip archive",
           "pickled.npz": "pickled Python objects, which are never loaded",
           "bare.npz": "not an .npz .* file \\(no 'metadata' record\\)",
           "missing.npz": "no such .* file"}
  for name, match in cases.items():
    with pytest.raises(error, match=match) as info:
      loader(tmp_path / name)
    assert "allow_pickle" not in str(info.value)
  (tmp_path / "folder.npz").mkdir()
  with pytest.raises(error, match="not a file"):
    loader(tmp_path / "folder.npz")


def test_bad_readings_name_the_row_field_and_index_and_bad_signs_their_shape():
  policy = Policy.load("tests/fixtures/door_any_signs.npz")
  assert policy.contract.observe_door_signs
  obs = np.zeros((4, layout.OBS_SIZE))
  obs[2, layout.OBS_SLICES["lidar"].start + 3] = np.nan
  obs[3, 0] = np.inf
  with pytest.raises(ValueError, match=r"row 2, 3: joint_pos\[0\], lidar\[3\]"):
    policy.act_batch(obs, door_signs=(1.0, 1.0))
  for signs in ((1.0, 1.0, 1.0), np.ones((3, 2)), np.ones((4, 3))):
    with pytest.raises(ValueError, match=r"door_signs must have shape \(2,\) or \(4, 2\)"):
      policy.act_batch(np.zeros((4, layout.OBS_SIZE)), door_signs=signs)
  assert policy.act_batch(np.zeros((4, layout.OBS_SIZE)), door_signs=np.ones((4, 2))).shape == (4, 9)


def test_one_door_width_range_for_every_command(capsys):
  lo, hi = rs.SUPPORTED_DOOR_WIDTHS
  assert rs.DOOR_WIDTH_RANGE[0] >= lo and rs.DOOR_WIDTH_RANGE[1] <= hi
  assert lo > rs.ROBOT_WIDTH  # the robot passes the narrowest door it accepts
  assert rs.check_door_width(lo) == lo and rs.check_door_width(hi) == hi
  from envs import registry
  from mjxdoor import scene
  from mjxdoor.benchmark import config as bconfig
  for bad in (lo - 0.05, hi + 0.05):
    for make in (lambda w: scene.SceneConfig(width=w),
                 lambda w: registry.config("door_push_ccw", doors={"width_range": (w, w)}),
                 lambda w: bconfig.from_dict({"widths": [w]})):
      with pytest.raises(ValueError, match=f"outside the supported {lo}–{hi} m"):
        make(bad)
    for argv in (["apf", "--width", str(bad)], ["run-policy", "--policy", SHIPPED, "--width", str(bad)],
                 ["benchmark", "--widths", str(bad)]):
      assert cli.main(argv) == 2
      assert f"outside the supported {lo}–{hi} m" in capsys.readouterr().err
  assert f"{lo:.1f}–{hi:.1f}" in cli.build_parser()._subparsers._group_actions[0].choices["apf"].format_help()  # pylint: disable=protected-access


def test_export_of_a_run_without_checkpoints_creates_nothing(tmp_path, capsys):
  from mjxdoor import experiment
  run = tmp_path / "run"
  run.mkdir()
  (run / "config.toml").write_text(experiment.dumps(experiment.load("smoke_cpu")))
  assert cli.main(["export", str(run)]) == 2
  assert "has no checkpoints/ directory" in capsys.readouterr().err
  assert sorted(p.name for p in run.iterdir()) == ["config.toml"]


def _tiny_run(tmp_path):
  from tests.test_training import _cfg
  from agents.sac import runner
  run = tmp_path / "run"
  runner.train(_cfg(total_env_steps=3200, checkpoint_every=640), run, progress=False,
               max_chunks=4)
  return run


def test_a_damaged_newest_checkpoint_names_itself_and_the_run_goes_on_from_an_older_one(
    tmp_path, caplog):
  from agents.checkpoint import Checkpointer, SET_ASIDE, saved_leaves
  from agents.sac import runner
  run = _tiny_run(tmp_path)
  steps = Checkpointer(run / "checkpoints").all_steps()
  assert len(steps) >= 2
  newest, older = max(steps), sorted(steps)[-2]
  for f in (run / "checkpoints" / str(newest)).rglob("*"):
    if f.is_file() and f.stat().st_size > 100:
      f.write_bytes(b"\x00garbage" * 8)
  with pytest.raises(ValueError) as info:
    runner.train(None, run, resume=True, progress=False)
  message = str(info.value)
  assert f"checkpoints/{newest} could not be restored" in message
  assert "--from-checkpoint STEP" in message and str(older) in message
  assert len(message.splitlines()) == 1  # no pages of TensorStore detail
  # The damaged step stays on disk; the run goes on from the older one, which it sets aside.
  resumed = runner.train(None, run, resume=True, progress=False, from_checkpoint=older)
  assert resumed["finished"]
  (aside,) = (run / SET_ASIDE).iterdir()
  assert (aside / str(newest)).is_dir()
  # Its wall clock adds up across the resume: no row goes back in time.
  walls = [float(r.split(",")[2]) for r in (run / "metrics.csv").read_text().splitlines()[1:]]
  assert walls == sorted(walls)
  # A damaged checkpoint's metadata puts no library log lines into later commands' output.
  shutil.copytree(aside / str(newest), run / "checkpoints" / "999999")
  for f in (run / "checkpoints" / "999999").rglob("*METADATA*"):
    f.write_text("{not json")
  caplog.clear()
  with caplog.at_level(logging.INFO):
    assert older in Checkpointer(run / "checkpoints").all_steps()
    saved, step = saved_leaves(run / "checkpoints", older)
  assert step == older and saved
  assert not [r for r in caplog.records if r.name == "absl" and r.levelno >= logging.WARNING]
