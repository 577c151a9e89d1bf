"""Learned handle segmentation: generator labels, numpy/flax parity, training, export, safety."""
import dataclasses
import json
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxdoor import scene
from mjxdoor.onboard import handle_detection as hd
from mjxdoor.onboard import segmentation as seg
from mjxdoor.seg import config as seg_config
from mjxdoor.seg import dataset, export as seg_export, train
from mjxdoor.seg.model import SegNet, SegNetConfig

SHIPPED = pathlib.Path(__file__).resolve().parent.parent / "artifacts" / "handle_seg.npz"
PARITY_TOL = 1e-4
TINY = SegNetConfig(width1=4, width2=6, width3=8, fuse_width=4, class_hidden=8)
H, W = seg.IMAGE_SHAPE


def _params(cfg=TINY, seed=0, scale=1.0):
  net = SegNet(cfg)
  x = jnp.zeros((1, H // seg.PATCH, W // seg.PATCH, seg.PATCH ** 2 * seg.INPUT_CHANNELS))
  params = net.init(jax.random.PRNGKey(seed), x)
  # Non-zero biases so the parity check covers them.
  keys = iter(jax.random.split(jax.random.PRNGKey(seed + 1), 64))
  params = jax.tree.map(lambda a: a * scale + 0.05 * jax.random.normal(next(keys), a.shape), params)
  return net, params


def _export(tmp_path, params, cfg=TINY, name="seg.npz"):
  exp = seg_config.SegExperimentConfig(name="test", model=cfg)
  return seg_export.write(tmp_path / name, params, exp, {"experiment": "test"})


# ------------------------------------------------------------------ the generator
def test_generator_masks_are_the_handles_geometry():
  """Every masked pixel's camera ray hits a handle geom, unmasked pixels' rays do not, and
  the depth image agrees with the ray's hit distance."""
  cfg = scene.SceneConfig(width=1.1, handle="bar", opening="pull_cw")
  door = dataset._Door(cfg, 320, 240)
  rng = np.random.default_rng(3)
  assert any(door.place_camera(rng, 0.9, 0.3, (0.2, -0.1), toward_handle=True) for _ in range(30))
  door.appearance(rng, dataset.TRAIN.hue_bands, shadows=False)
  _, depth, mask = door.render()
  door.close()
  assert mask.sum() > 300
  m, d, k = door.m, door.d, door.k
  rot, pos = d.cam_xmat[door.cam].reshape(3, 3), d.cam_xpos[door.cam]
  groups = np.array([1, 1, 1, 0, 0, 0], np.uint8)  # what the renderer draws by default
  geom = np.zeros(1, np.int32)
  rows, cols = np.nonzero(mask)
  picks = [(r, c, True) for r, c in zip(rows[::7], cols[::7])]
  rows, cols = np.nonzero(~mask)
  picks += [(r, c, False) for r, c in zip(rows[::331], cols[::331])]
  for r, c, inside in picks:
    ray = rot @ np.array([(c + 0.5 - k.cx) / k.fx, -(r + 0.5 - k.cy) / k.fy, -1.0])
    dist = mujoco.mj_ray(m, d, pos, ray, groups, 1, -1, geom)  # ray not normalised: dist = depth
    hit_handle = dist >= 0 and int(geom[0]) in door.handle_geoms
    if abs(dist - depth[r, c]) < 0.01:  # skip the pixels whose centre ray grazes an edge
      assert hit_handle == inside, (r, c, inside, int(geom[0]))


def test_generator_is_reproducible_and_labels_follow_the_rules():
  split = dataset.TRAIN.replace(views_per_group=3, none_fraction=0.3, broken_fraction=0.2)
  a = dataset.generate(split, 7, seed=5, width=160, height=120)
  b = dataset.generate(split, 7, seed=5, width=160, height=120)
  for key in ("rgb", "depth", "mask", "label"):
    np.testing.assert_array_equal(a[key], b[key])
  assert a["rgb"].shape == (7, 120, 160, 3) and a["depth"].dtype == np.float32
  pixels = a["mask"].sum((1, 2))
  for i in range(7):
    if pixels[i] >= seg.MIN_MASK_PIXELS:
      assert seg.CLASSES[a["label"][i]] == a["handle"][i]
    else:
      assert a["label"][i] == 0 and pixels[i] == 0
    if a["broken"][i]:
      assert a["label"][i] == 0
  assert set(a["handle"][:3]) == {"lever"} and set(a["handle"][3:6]) == {"knob"}
  c = dataset.generate(split, 7, seed=6, width=160, height=120)
  assert not np.array_equal(a["rgb"], c["rgb"])
  # Groups rendered by parallel processes give the same split, in the same order.
  p = dataset.generate(split, 7, seed=5, width=160, height=120, workers=2)
  for key in ("rgb", "depth", "mask", "label", "handle"):
    np.testing.assert_array_equal(a[key], p[key])


def test_the_heldout_split_shares_no_range_with_training():
  def overlap(bands_a, bands_b):
    return any(min(a1, b1) > max(a0, b0) for a0, a1 in bands_a for b0, b1 in bands_b)
  assert not overlap(dataset.TRAIN.hue_bands, dataset.HELDOUT.hue_bands)
  assert not overlap(dataset.TRAIN.distance_bands, ((1.6, 1.9),))
  assert overlap(dataset.HELDOUT.distance_bands, ((1.6, 1.9),))


# ------------------------------------------------------------------ the network
def _layers(cfg, params) -> dict:
  return {n: tuple(np.asarray(params["params"][n][p]) for p in ("kernel", "bias"))
          for n in cfg.layer_names()}


@pytest.mark.parametrize("refine_width", [0, 6])
def test_numpy_network_equals_flax_on_random_images(refine_width):
  cfg = SegNetConfig(width1=8, width2=12, width3=16, fuse_width=8, class_hidden=8,
                     refine_width=refine_width)
  net, params = _params(cfg)
  rng = np.random.default_rng(0)
  h, w = 64, 96  # the network is convolutional: any multiple of 16 (the robot's is 240×320)
  rgb = rng.integers(0, 256, (2, h, w, 3)).astype(np.uint8)
  depth = rng.uniform(0.2, 5.0, (2, h, w)).astype(np.float32)
  depth[0, 5:9, 7:30] = np.nan  # holes read as far, in both
  x = seg.preprocess(rgb, depth, jnp)
  np.testing.assert_allclose(np.asarray(x[1]), seg.preprocess(rgb[1], depth[1]), atol=1e-5)
  np.testing.assert_allclose(seg.cells_to_pixels(np.asarray(x[1]), seg.PATCH, np),
                             seg.pixel_features(rgb[1], depth[1]), atol=1e-5)
  mask_j, cls_j = jax.jit(net.apply)(params, x)
  layers = _layers(cfg, params)
  assert ("refine_out" in layers) == bool(refine_width)
  for i in range(2):
    pixels = seg.pixel_features(rgb[i], depth[i])
    mask_n, cls_n = seg.forward(layers, seg.space_to_depth(pixels, seg.PATCH, np))
    if refine_width:
      coarse = mask_n
      mask_n = seg.refine(layers, pixels, coarse)
      assert np.abs(mask_n - coarse).max() > 1e-2  # the refinement changed the logits
    assert mask_n.shape == (h, w) and np.abs(mask_n).max() > 1e-2
    np.testing.assert_allclose(mask_n, np.asarray(mask_j[i]), atol=PARITY_TOL)
    np.testing.assert_allclose(cls_n, np.asarray(cls_j[i]), atol=PARITY_TOL)


def test_the_robot_refines_near_the_handle_as_over_the_whole_frame(tmp_path):
  cfg = SegNetConfig(width1=4, width2=6, width3=8, fuse_width=4, class_hidden=8, refine_width=6)
  _, params = _params(cfg)
  model = seg.HandleSegmenter.load(_export(tmp_path, params, cfg))
  assert model.refined and model.metadata["schema_version"] == seg.SCHEMA_VERSION == 2
  rng = np.random.default_rng(1)
  rgb = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
  depth = rng.uniform(0.5, 3.0, (H, W)).astype(np.float32)
  pixels = seg.pixel_features(rgb, depth)
  coarse, _ = seg.forward(model.layers, seg.space_to_depth(pixels, seg.PATCH, np))
  whole = seg.refine(model.layers, pixels, coarse)
  for r0, c0 in ((100, 150), (0, 0), (H - 12, W - 20)):  # inside and at the image's edges
    blob = np.zeros((H, W), bool)
    blob[r0:r0 + 12, c0:c0 + 20] = True
    near = model._refined_mask(pixels, coarse, blob)  # pylint: disable=protected-access
    box = np.zeros((H, W), bool)
    box[max(r0 - seg.REFINE_MARGIN, 0):r0 + 12 + seg.REFINE_MARGIN,
        max(c0 - seg.REFINE_MARGIN, 0):c0 + 20 + seg.REFINE_MARGIN] = True
    np.testing.assert_array_equal(near[box], (whole > 0)[box])
    assert not near[~box].any()  # nothing is looked for away from the cell network's blob
    assert 0 < near.sum() < box.sum()  # random weights: a mixed window, so the check bites


def test_space_to_depth_round_trip_keeps_pixel_positions():
  x = np.arange(2 * 8 * 12).reshape(2, 8, 12, 1).astype(np.float32)
  cells = seg.space_to_depth(x, 4, np)
  assert cells.shape == (2, 2, 3, 16)
  assert cells[0, 1, 2, 5] == x[0, 4 + 1, 8 + 1, 0]  # sub-pixel 5 = row 1, column 1 of the cell
  np.testing.assert_array_equal(seg.depth_to_space(cells, 4, np), x[..., 0])


def test_mask_pool_stays_finite_for_extreme_logits():
  features = np.ones((1, 2, 2, 3))
  head = np.full((1, 2, 2, seg.PATCH ** 2), -1e4)
  head[0, 0, 0] = 1e4  # one certain handle cell among certain background
  with np.errstate(over="raise", invalid="raise"):
    pooled = seg.mask_pool(features, head, np)
  assert np.allclose(pooled, 1.0 / (1.0 + 1e-3))


def test_largest_blob_drops_a_stray_blob():
  mask = np.zeros((H, W), bool)
  mask[100:120, 100:140] = True   # the handle
  mask[10:14, 300:304] = True     # a false blob far away
  kept = seg.largest_blob(mask)
  assert kept[100:120, 100:140].all() and not kept[10:14, 300:304].any()


# ------------------------------------------------------------------ training and export
def _synthetic_split(n, seed):
  """Doors with a bright bar 6 cm proud of them: enough for a loss to fall."""
  rng = np.random.default_rng(seed)
  rgb = rng.integers(60, 120, (n, H, W, 3)).astype(np.uint8)
  depth = np.full((n, H, W), 1.5, np.float32) + rng.normal(0, 0.003, (n, H, W)).astype(np.float32)
  mask = np.zeros((n, H, W), bool)
  label = np.zeros(n, np.int8)
  for i in range(n):
    if i % 4:
      r, c = rng.integers(20, H - 40), rng.integers(20, W - 80)
      mask[i, r:r + 8, c:c + 50] = True
      rgb[i][mask[i]] = 220
      depth[i][mask[i]] -= 0.06
      label[i] = 1 + i % 3
  return {"rgb": rgb, "depth": depth, "mask": mask, "label": label,
          "distance": np.full(n, 1.5, np.float32)}


def test_a_tiny_training_run_lowers_the_loss_checkpoints_and_exports(tmp_path):
  cfg = seg_config.load("seg_handles", [
      "model.width1=4", "model.width2=6", "model.width3=8", "model.fuse_width=8", "model.class_hidden=8",
      "train.steps=40", "train.batch_size=4", "train.eval_every=0", "train.eval_images=4",
      "train.checkpoint_every=20", "train.learning_rate=0.01", "train.warmup_steps=2",
      "train.grey_fraction=0", "train.brightness_jitter=0"])
  result = train.train(cfg, tmp_path / "run", log=lambda *_: None,
                       data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))
  # Untrained, the loss stays at ~2.37 (±0.02 from batch to batch); 40 steps take it below 2.1.
  assert result["steps"] == 40 and result["loss_last"] < 0.9 * result["loss_first"]
  assert sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir() if p.name.isdigit()) == ["20", "40"]
  assert json.loads((tmp_path / "run" / "eval.json").read_text())["steps"] == 40
  model = seg.HandleSegmenter.load(result["export"])
  assert model.metadata["provenance"]["step"] == 40 and model.metadata["model"]["width1"] == 4
  # Training on from that run starts where it ended, not from an untrained loss.
  more = dataclasses.replace(cfg, train=dataclasses.replace(
      cfg.train, steps=2, learning_rate=1e-4, init_from=str(tmp_path / "run")))
  again = train.train(more, tmp_path / "again", log=lambda *_: None,
                      data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))
  assert again["loss_first"] < 0.95 * result["loss_first"]
  # The exported file holds the same weights: the same first loss on the same batch.
  from_file = dataclasses.replace(more, train=dataclasses.replace(more.train, init_from=result["export"]))
  again_file = train.train(from_file, tmp_path / "again_file", log=lambda *_: None,
                           data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))
  assert again_file["loss_first"] == pytest.approx(again["loss_first"], rel=1e-5)
  other = dataclasses.replace(more, model=dataclasses.replace(cfg.model, width1=6))
  with pytest.raises(ValueError, match="could not be restored"):
    train.train(other, tmp_path / "other", log=lambda *_: None,
                data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))
  with pytest.raises(ValueError, match="no checkpoints"):
    train.warm_start(tmp_path / "nowhere", None)
  # A missing file is named before any view is rendered (data=None would render them).
  missing = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, init_from=str(tmp_path / "nope.npz")))
  with pytest.raises(ValueError, match="nope.npz"):
    train.train(missing, tmp_path / "missing", log=lambda *_: None)
  # A refinement trained alone onto a file without one: the cell network stays as it was.
  cells_only = _rewrite(result["export"], tmp_path / "cells.npz", _schema_1, fix_checksum=True)
  refine_only = dataclasses.replace(cfg, train=dataclasses.replace(
      cfg.train, steps=30, init_from=str(cells_only), trainable="refine"))
  refined = train.train(refine_only, tmp_path / "refined", log=lambda *_: None,
                        data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))
  before, after = seg.HandleSegmenter.load(cells_only), seg.HandleSegmenter.load(refined["export"])
  for name in seg.LAYERS:
    for a, b in zip(before.layers[name], after.layers[name]):
      np.testing.assert_array_equal(a, b)
  assert after.refined and np.abs(after.layers["refine_out"][0]).max() > 0  # it learned ...
  assert refined["loss_last"] < refined["loss_first"]  # ... and the loss fell
  # The class head refitted alone on whole frames: its input is what the network pools,
  # every other layer stays, and the step kept is the best on the held-back views.
  from mjxdoor.seg import class_head
  frames = _synthetic_split(6, 2)
  trained = train.warm_start(result["export"], _params(cfg.model)[1])
  net = SegNet(cfg.model)
  _, cls_logits = net.apply(trained, seg.preprocess(frames["rgb"], frames["depth"], jnp))
  feats = class_head.pooled_features(net, trained, frames["rgb"], frames["depth"], batch=4)
  head = {k: trained["params"][k] for k in seg.CLASS_HEAD}
  np.testing.assert_allclose(np.asarray(class_head.head_logits(head, feats)), np.asarray(cls_logits),
                             atol=1e-5)
  refit_cfg = dataclasses.replace(cfg, train=dataclasses.replace(
      cfg.train, steps=30, eval_every=5, batch_size=8, init_from=result["export"],
      trainable="class_head"))
  refit = train.train(refit_cfg, tmp_path / "refit", log=lambda *_: None,
                      data=(_synthetic_split(20, 0), _synthetic_split(4, 1)))
  source, refitted = seg.HandleSegmenter.load(result["export"]), seg.HandleSegmenter.load(refit["export"])
  for name in cfg.model.layer_names():
    same = all(np.array_equal(a, b) for a, b in zip(source.layers[name], refitted.layers[name]))
    assert same == (name not in seg.CLASS_HEAD or refit["class_head_step_kept"] == 0), name
  checks = [r for r in _read_csv(tmp_path / "refit" / "metrics.csv") if r.get("val_class_accuracy")]
  assert [int(r["step"]) for r in checks] == [0, 5, 10, 15, 20, 25, 30]
  accs = [float(r["val_class_accuracy"]) for r in checks]
  kept = refit["class_head_step_kept"]
  assert kept > 0  # on these views the refit does better than the crop-trained head
  assert accs[kept // 5] == max(accs) and all(a < max(accs) for a in accs[:kept // 5])
  narrow = seg_config.load("seg_handles", ["model.width1=6"])
  with pytest.raises(ValueError, match="layers .* differ"):
    train.train(dataclasses.replace(narrow, train=from_file.train), tmp_path / "narrow",
                log=lambda *_: None, data=(_synthetic_split(16, 0), _synthetic_split(4, 1)))


def test_the_learning_rate_decays_to_the_end_of_steps_or_of_the_time_budget():
  t = seg_config.SegTrainConfig(steps=1000, warmup_steps=100, learning_rate=1e-3)
  assert train.learning_rate(t, 50, 0.0) == pytest.approx(5e-4)
  assert train.learning_rate(t, 100, 0.0) == pytest.approx(1e-3)
  assert train.learning_rate(t, 550, 1e6) == pytest.approx(1e-3 * (0.02 + 0.98 * 0.5))
  assert train.learning_rate(t, 1000, 0.0) == pytest.approx(1e-3 * train.FINAL_LR_SHARE)
  # With a wall-time budget the clock can end the cosine first: halfway through the budget
  # is halfway down the cosine however few steps were taken; at the budget, the floor.
  with pytest.raises(ValueError, match="time_budget_s"):
    seg_config.SegTrainConfig(time_budget_s=-1.0)
  timed = dataclasses.replace(t, time_budget_s=60.0)
  assert train.learning_rate(timed, 200, 30.0) == pytest.approx(1e-3 * (0.02 + 0.98 * 0.5))
  assert train.learning_rate(timed, 200, 90.0) == pytest.approx(1e-3 * train.FINAL_LR_SHARE)
  assert train.learning_rate(timed, 550, 1.0) == pytest.approx(train.learning_rate(t, 550, 1.0))


def test_colour_jitter_greys_and_scales_without_making_a_hue():
  rng = np.random.default_rng(0)
  rgb = rng.integers(20, 120, size=(64, 8, 8, 3)).astype(np.uint8)
  out = train.jitter_colours(rgb, np.random.default_rng(1), grey_fraction=0.5, brightness=0.3)
  assert out.dtype == np.float32 and out.shape == rgb.shape
  grey = np.ptp(out, axis=-1).max((1, 2)) < 1e-3
  assert 16 < grey.sum() < 48  # about half, and the rest keep their colour
  luma = rgb[grey].astype(np.float32) @ train.LUMA  # grey = an affine map of the luminance
  assert all(np.corrcoef(o[..., 0].ravel(), l.ravel())[0, 1] > 0.9999 for o, l in zip(out[grey], luma))
  # A colour crop's pixels keep their hue: the channel differences only scale together.
  x, y = rgb[~grey].astype(np.float32), out[~grey]
  inside = ((y > 0) & (y < 255)).all(-1)
  dx, dy = x[..., 0] - x[..., 1], y[..., 0] - y[..., 1]
  ex, ey = x[..., 2] - x[..., 1], y[..., 2] - y[..., 1]
  np.testing.assert_allclose((dx * ey - dy * ex)[inside], 0.0, atol=1e-2)
  assert not np.allclose(y, x)  # and they did change
  plain = train.jitter_colours(rgb, np.random.default_rng(1), 0.0, 0.0)
  np.testing.assert_array_equal(plain, rgb.astype(np.float32))
  for bad in ('train.grey_fraction=1.5', 'train.brightness_jitter=1.0'):
    with pytest.raises(ValueError, match=bad.split("=")[0]):
      seg_config.load("seg_handles", [bad])


def test_training_applies_the_colour_augmentation_to_every_batch(tmp_path, monkeypatch):
  seen = []
  jitter = train.jitter_colours

  def counting(rgb, rng, grey_fraction, brightness):
    seen.append((rgb.shape, grey_fraction, brightness))
    return jitter(rgb, rng, grey_fraction, brightness)

  monkeypatch.setattr(train, "jitter_colours", counting)
  cfg = seg_config.load("seg_handles", [
      "model.width1=4", "model.width2=6", "model.width3=8", "model.fuse_width=8", "model.class_hidden=8",
      "model.refine_width=0", "train.steps=3", "train.batch_size=2", "train.eval_every=0",
      "train.eval_images=4", "train.checkpoint_every=3", "train.crop=[64, 64]",
      "train.grey_fraction=0.5", "train.brightness_jitter=0.2"])
  train.train(cfg, tmp_path / "run", log=lambda *_: None,
              data=(_synthetic_split(8, 0), _synthetic_split(4, 1)))
  assert seen == [((2, 64, 64, 3), 0.5, 0.2)] * 3


def test_experiment_files_are_typed_and_checked():
  cfg = seg_config.load("seg_handles")
  assert cfg.name == "seg_handles" and cfg.train.crop == (128, 160)
  with pytest.raises(ValueError, match="unknown key"):
    seg_config.load({"train": {"stepz": 3}})
  with pytest.raises(ValueError, match="unknown section"):
    seg_config.load({"sac": {}})
  with pytest.raises(ValueError, match="must be an integer"):
    seg_config.load({"train": {"steps": 2.5}})
  with pytest.raises(ValueError, match="multiples of 16"):
    seg_config.load("seg_handles", ["train.crop=[100, 160]"])
  with pytest.raises(ValueError, match="train.trainable 'heads' unknown"):
    seg_config.load("seg_handles", ['train.trainable="heads"'])
  with pytest.raises(ValueError, match="needs train.init_from"):
    seg_config.load("seg_handles", ['train.trainable="refine"'])
  with pytest.raises(ValueError, match="model.refine_width > 0"):
    seg_config.load("seg_handles", ['train.trainable="refine"', 'train.init_from="x.npz"',
                                    "model.refine_width=0"])
  with pytest.raises(ValueError, match="refine_width must be >= 0"):
    seg_config.load("seg_handles", ["model.refine_width=-1"])
  round_trip = tmp = seg_config.dumps(cfg)
  import tomllib
  assert seg_config.load(tomllib.loads(tmp)) == cfg and "[model]" in round_trip


def _read_csv(path):
  import csv
  with open(path, encoding="utf-8") as f:
    return list(csv.DictReader(f))


def _schema_1(a):
  """A file from before the refinement: the cell network alone."""
  for name in seg.REFINE_LAYERS:
    del a[f"{name}_kernel"], a[f"{name}_bias"]
  meta = json.loads(str(a["metadata"]))
  meta["schema_version"], meta["refine"] = 1, None
  a["metadata"] = np.asarray(json.dumps(meta))


def _rewrite(path, out, change, fix_checksum=False):
  with np.load(path, allow_pickle=False) as f:
    arrays = {k: f[k] for k in f.files}
  change(arrays)
  if fix_checksum:
    meta = json.loads(str(arrays.pop("metadata")))
    from mjxdoor.onboard.npzfile import sign
    meta = sign(meta, arrays)
    arrays["metadata"] = np.asarray(json.dumps(meta))
  np.savez(out, **arrays)
  return out


def test_corrupted_or_mismatched_files_are_refused(tmp_path):
  _, params = _params()
  path = _export(tmp_path, params)
  assert seg.HandleSegmenter.load(path).metadata["classes"] == list(seg.CLASSES)
  data = path.read_bytes()
  (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
  with pytest.raises(seg.SegmentationFileError, match="not a readable"):
    seg.HandleSegmenter.load(tmp_path / "cut.npz")

  def tamper(a):
    a["dec1_bias"] = a["dec1_bias"] + 1
  with pytest.raises(seg.SegmentationFileError, match="checksum"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "t.npz", tamper))

  def meta_change(**kv):
    def change(a):
      meta = json.loads(str(a["metadata"]))
      for k, v in kv.items():
        meta[k] = v(meta[k]) if callable(v) else v
      a["metadata"] = np.asarray(json.dumps(meta))
    return change
  with pytest.raises(seg.SegmentationFileError, match="schema version 3; this runtime reads version 1 or 2"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "v.npz", meta_change(schema_version=3)))
  with pytest.raises(seg.SegmentationFileError, match="refine"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "r.npz",
                                      meta_change(refine=lambda r: {**r, "logit_scale": 1.0}),
                                      fix_checksum=True))

  def wrong_refine(a):
    a["refine2_kernel"] = a["refine2_kernel"][:, :, :-1]
  with pytest.raises(seg.SegmentationFileError, match="'refine2' has shape"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "rs.npz", wrong_refine, fix_checksum=True))

  old = seg.HandleSegmenter.load(_rewrite(path, tmp_path / "v1.npz", _schema_1, fix_checksum=True))
  assert seg.HandleSegmenter.load(path).refined and not old.refined
  with pytest.raises(seg.SegmentationFileError, match="format"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "f.npz", meta_change(format="mjxdoor-policy")))
  with pytest.raises(seg.SegmentationFileError, match="input"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "p.npz",
                                      meta_change(input=lambda i: {**i, "patch": 2}), fix_checksum=True))
  with pytest.raises(seg.SegmentationFileError, match="classes"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "c.npz",
                                      meta_change(classes=["none", "knob", "lever", "bar"]),
                                      fix_checksum=True))

  def wrong_shape(a):
    a["enc2_kernel"] = a["enc2_kernel"][:, :, :-1]
  with pytest.raises(seg.SegmentationFileError, match="'enc2' has shape"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "s.npz", wrong_shape, fix_checksum=True))

  def missing(a):
    del a["cls_out_bias"], a["refine_out_bias"]
  with pytest.raises(seg.SegmentationFileError, match=r"missing arrays \['cls_out_bias', 'refine_out_bias'\]"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "m.npz", missing, fix_checksum=True))

  def nan(a):
    a["stem_bias"] = a["stem_bias"] * np.nan
  with pytest.raises(seg.SegmentationFileError, match="finite"):
    seg.HandleSegmenter.load(_rewrite(path, tmp_path / "n.npz", nan, fix_checksum=True))


# ------------------------------------------------------------------ safety on the robot
def _eager(tmp_path):
  """A network that calls everything a lever: only the input checks stand between a bad
  frame and a pose."""
  _, params = _params()
  p = jax.tree.map(np.array, params)
  p["params"]["head"]["kernel"] *= 0
  p["params"]["head"]["bias"][:] = 5.0
  p["params"]["cls_out"]["kernel"] *= 0
  p["params"]["cls_out"]["bias"][:] = [-5.0, 5.0, -5.0, -5.0]
  return seg.HandleSegmenter.load(_export(tmp_path, p, name="eager.npz"))


def test_black_saturated_or_nan_frames_give_no_handle_never_a_pose(tmp_path):
  eager = _eager(tmp_path)
  rng = np.random.default_rng(0)
  rgb = rng.integers(40, 200, (H, W, 3)).astype(np.uint8)
  depth = rng.uniform(1.0, 1.2, (H, W)).astype(np.float32)
  assert eager.predict(rgb, depth).found  # the control: an ordinary frame passes the checks
  k = hd.Intrinsics.from_fovy(58.0, W, H)
  bad = {"black": (np.zeros_like(rgb), depth), "saturated": (np.full_like(rgb, 255), depth),
         "nan rgb": (np.where(rng.uniform(size=rgb.shape) < 0.01, np.nan, rgb), depth),
         "nan depth": (rgb, np.full_like(depth, np.nan)), "no depth": (rgb, np.zeros_like(depth))}
  for name, (r, d) in bad.items():
    s = eager.predict(r, d)
    assert not s.found and not s.mask.any() and s.reason, name
    with pytest.raises(hd.NoHandle):
      hd.estimate(d, s.mask, k, np.eye(4))


@pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped model")
def test_the_shipped_model_finds_a_rendered_handle_and_rejects_broken_frames():
  from mjxdoor.sim.robot import SimRobot
  from mjxdoor.sim.st1_benchmark import CAMERA_AHEAD
  model = seg.HandleSegmenter.load(SHIPPED)
  robot = SimRobot(scene.SceneConfig(width=1.0, handle="knob", base_pose=(-1.5 - CAMERA_AHEAD, -0.2, 0.0)))
  rgb, depth, mask, k, pose = robot.handle_view()
  s = model.predict(rgb, depth)
  assert s.handle_class == "knob" and (s.mask & mask).sum() / (s.mask | mask).sum() > 0.7
  ref = hd.estimate(depth, mask, k, pose, rng=np.random.default_rng(1)).position
  est = hd.estimate(depth, s.mask, k, pose, rng=np.random.default_rng(1)).position
  assert np.linalg.norm(est - ref) < 0.02
  wrapped = seg.SegmentedRobot(robot, model, "bbox")
  assert wrapped.handle_class() == "knob"
  box = wrapped.handle_view()[2]
  assert box.sum() > s.mask.sum() and (box & s.mask).sum() == s.mask.sum()
  assert not model.predict(np.zeros_like(rgb), depth).found
  assert not model.predict(np.full_like(rgb, 255), depth).found
  assert not model.predict(rgb, np.full_like(depth, np.nan)).found
  robot.close()


def test_segmentation_runs_with_numpy_alone(tmp_path):
  _, params = _params()
  path = _export(tmp_path, params)
  code = (
      "import sys, numpy as np\n"
      "BLOCKED = ('jax', 'jaxlib', 'flax', 'mujoco', 'optax', 'orbax', 'brax')\n"
      "class Block:\n"
      "  def find_spec(self, name, path=None, target=None):\n"
      "    if name.split('.')[0] in BLOCKED: raise ImportError('blocked: ' + name)\n"
      "sys.meta_path.insert(0, Block())\n"
      "from mjxdoor.onboard import segmentation as seg\n"
      f"m = seg.HandleSegmenter.load({str(path)!r})\n"
      "s = m.predict(np.full((240, 320, 3), 90, np.uint8), np.ones((240, 320), np.float32))\n"
      "print(s.mask.shape, sorted(x for x in sys.modules if x.split('.')[0] in BLOCKED))\n")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "(240, 320) []"


class _FakeRobot:
  """A robot interface with one fixed wrist view."""

  def __init__(self, rgb, depth, mask):
    self.view = (rgb, depth, mask, hd.Intrinsics.from_fovy(58.0, W, H), np.eye(4))
    self.control_dt = 0.2

  def handle_view(self):
    return self.view

  def handle_class(self):
    return "bar"


def test_segmented_robot_replaces_only_the_mask_and_class(tmp_path):
  eager = _eager(tmp_path)
  rng = np.random.default_rng(1)
  rgb = rng.integers(40, 200, (H, W, 3)).astype(np.uint8)
  depth = np.full((H, W), 1.2, np.float32)
  truth = np.zeros((H, W), bool)
  truth[50:60, 70:90] = True
  robot = _FakeRobot(rgb, depth, truth)
  passthrough = seg.SegmentedRobot(robot, None, "renderer")
  assert passthrough.handle_view()[2] is truth and passthrough.handle_class() == "bar"
  assert passthrough.control_dt == 0.2
  learned = seg.SegmentedRobot(robot, eager, "learned")
  view = learned.handle_view()
  assert view[0] is rgb and view[1] is depth and view[2].all()  # the eager network's mask
  assert learned.handle_class() == "lever"
  dark = seg.SegmentedRobot(_FakeRobot(np.zeros_like(rgb), depth, truth), eager, "learned")
  assert not dark.handle_view()[2].any()
  with pytest.raises(ValueError, match="no handle in view"):
    dark.handle_class()
  with pytest.raises(ValueError, match="needs a segmentation model"):
    seg.SegmentedRobot(robot, None, "bbox")
  box = np.zeros((H, W), bool)
  box[3, 5] = box[9, 2] = True
  assert seg.bbox_mask(box).sum() == 7 * 4 and seg.bbox_mask(box)[3:10, 2:6].all()


def test_with_masks_defaults_to_the_learned_model_when_one_is_shipped(tmp_path, monkeypatch):
  _, params = _params()
  path = _export(tmp_path, params)
  robot = _FakeRobot(np.zeros((H, W, 3), np.uint8), np.ones((H, W), np.float32), np.zeros((H, W), bool))
  assert seg.with_masks(robot, "renderer", path) is robot
  assert seg.with_masks(robot, "bbox", path).source == "bbox"
  monkeypatch.setattr(seg, "SHIPPED_MODEL", path)
  assert seg.with_masks(robot).source == "learned"
  monkeypatch.setattr(seg, "SHIPPED_MODEL", tmp_path / "absent.npz")
  assert seg.with_masks(robot) is robot
  assert seg.with_masks(robot, None, path).source == "learned"


def test_the_class_head_refit_refuses_a_split_too_small_to_hold_views_back():
  from mjxdoor.seg import class_head
  net, params = _params()
  with pytest.raises(ValueError, match="needs at least 2 training views"):
    class_head.fit(net, params, _synthetic_split(1, 0), seg_config.SegTrainConfig(
        init_from="x.npz", trainable="class_head"), log=lambda *_: None)


def test_timing_against_measures_files_in_turns_and_gives_ratios():
  import time as _time
  from mjxdoor.seg import benchmark

  class Sleeper:
    def __init__(self, seconds):
      self.seconds, self.calls = seconds, 0

    def predict(self, rgb, depth):
      self.calls += 1
      _time.sleep(self.seconds)

  data = {"rgb": np.zeros((4, 2, 2, 3), np.uint8), "depth": np.zeros((4, 2, 2), np.float32)}
  fast, slow = Sleeper(0.002), Sleeper(0.008)
  out = benchmark.timing_against({"fast": fast, "slow": slow}, data, frames=4, rounds=3)
  assert fast.calls == slow.calls == 12  # every round times each file on every frame
  m = out["models"]
  assert m["fast"]["ratio_to_first"] == 1.0 and 2.5 < m["slow"]["ratio_to_first"] < 6
  assert m["slow"]["median_ms"] > m["fast"]["median_ms"] >= 2.0
