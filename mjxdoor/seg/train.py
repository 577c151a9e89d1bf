"""``mjxdoor train-seg EXPERIMENT``: render (or reuse) the splits, train, checkpoint, export.

(``train.trainable = "class_head"`` refits the class head alone instead: ``class_head.py``.)
One jitted step: a batch of raw images → ``segmentation.preprocess`` (jax) → ``SegNet`` →
weighted per-pixel cross-entropy + per-image soft Dice on the mask, cross-entropy on the class;
AdamW. The run directory gets ``config.toml``, ``metrics.csv`` (loss per 25 steps, held-out
IoU and class accuracy per evaluation), orbax checkpoints of parameters, optimiser state
and step, ``eval.json`` (the final held-out numbers) and ``handle_seg.npz`` (the export).
"""
from __future__ import annotations

import csv
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjxdoor.onboard import segmentation as seg
from mjxdoor.seg import class_head
from mjxdoor.seg import config as seg_config
from mjxdoor.seg import dataset
from mjxdoor.seg.model import SegNet



# ------------------------------------------------------------------ losses and metrics
def make_loss(net: SegNet, cfg: seg_config.SegTrainConfig):
  def loss_fn(params, rgb, depth, mask, label):
    logits, cls = net.apply(params, seg.preprocess(rgb, depth, jnp))
    target = mask.astype(jnp.float32)
    weight = 1.0 + (cfg.positive_weight - 1.0) * target
    bce = (weight * optax.sigmoid_binary_cross_entropy(logits, target)).sum() / weight.sum()
    p = jax.nn.sigmoid(logits)
    # Soft Dice per image, so that a far handle of 40 pixels weighs as much as a near one of
    # 4,000 (the per-view IoU does); a view without a handle is pushed towards an empty mask.
    axes = tuple(range(1, logits.ndim))
    dice = (1.0 - (2 * (p * target).sum(axes) + 1.0) / (p.sum(axes) + target.sum(axes) + 1.0)).mean()
    ce = optax.softmax_cross_entropy_with_integer_labels(cls, label.astype(jnp.int32)).mean()
    total = bce + cfg.dice_weight * dice + cfg.class_weight * ce
    return total, {"loss": total, "bce": bce, "dice": dice, "class_ce": ce}
  return loss_fn


def crops(data: dict, idx, size, on_handle: float, rng):
  """Crops (height, width) of the views ``idx``: around the handle's mask (jittered) with
  probability ``on_handle``, else anywhere. A crop keeps its view's class only when at least
  ``MIN_MASK_PIXELS`` of the handle are inside it (else ``none``, empty mask)."""
  ch, cw = size
  h, w = data["mask"].shape[1:]
  out = {k: [] for k in ("rgb", "depth", "mask", "label")}
  for i in idx:
    mask = data["mask"][i]
    rows, cols = np.nonzero(mask)
    if len(rows) and rng.uniform() < on_handle:
      r0 = int(rows.mean()) - ch // 2 + rng.integers(-ch // 2 + 8, ch // 2 - 8)
      c0 = int(cols.mean()) - cw // 2 + rng.integers(-cw // 2 + 8, cw // 2 - 8)
    else:
      r0, c0 = rng.integers(0, h - ch + 1), rng.integers(0, w - cw + 1)
    r0, c0 = int(np.clip(r0, 0, h - ch)), int(np.clip(c0, 0, w - cw))
    m = mask[r0:r0 + ch, c0:c0 + cw]
    keep = m.sum() >= seg.MIN_MASK_PIXELS
    out["rgb"].append(data["rgb"][i, r0:r0 + ch, c0:c0 + cw])
    out["depth"].append(data["depth"][i, r0:r0 + ch, c0:c0 + cw])
    out["mask"].append(m if keep else np.zeros_like(m))
    out["label"].append(data["label"][i] if keep else 0)
  return (np.stack(out["rgb"]), np.stack(out["depth"]), np.stack(out["mask"]),
          np.array(out["label"], np.int32))


LUMA = np.array([0.299, 0.587, 0.114], np.float32)
"""Rec. 601 luminance weights of R, G, B (``grey_fraction``)."""


def jitter_colours(rgb: np.ndarray, rng, grey_fraction: float, brightness: float) -> np.ndarray:
  """Training crops (B, H, W, 3) uint8 → float32 0..255: a ``grey_fraction`` share turned
  grey, then each scaled in brightness and contrast by factors in [1 − b, 1 + b]. Every
  change scales the three channels alike, so no crop takes a hue it did not have."""
  x = rgb.astype(np.float32)
  b = len(x)
  grey = rng.uniform(size=b) < grey_fraction
  luma = (x @ LUMA)[..., None]
  x = np.where(grey[:, None, None, None], luma, x)
  gain = rng.uniform(1 - brightness, 1 + brightness, size=(b, 1, 1, 1)).astype(np.float32)
  contrast = rng.uniform(1 - brightness, 1 + brightness, size=(b, 1, 1, 1)).astype(np.float32)
  mean = x.mean((1, 2, 3), keepdims=True)
  return np.clip((mean + contrast * (x - mean)) * gain, 0.0, 255.0)


def mask_metrics(pred: np.ndarray, true: np.ndarray) -> dict:
  """IoU over the views where the handle is labelled: per view, and pooled over pixels."""
  sel = true.reshape(len(true), -1).any(1)
  if not sel.any():
    return {"iou_mean": float("nan"), "iou_pooled": float("nan"), "views": 0}
  p, t = pred[sel].reshape(sel.sum(), -1), true[sel].reshape(sel.sum(), -1)
  inter, union = (p & t).sum(1), (p | t).sum(1)
  return {"iou_mean": float((inter / union).mean()), "iou_pooled": float(inter.sum() / union.sum()),
          "views": int(sel.sum())}


def evaluate_flax(net, params, data: dict, count: int | None = None, batch: int = 16) -> dict:
  """Held-out IoU (raw threshold at 0) and class accuracy with the flax network."""
  n = len(data["rgb"]) if count is None else min(count, len(data["rgb"]))
  fn = jax.jit(lambda p, r, d: net.apply(p, seg.preprocess(r, d, jnp)))
  preds, classes = [], []
  for i in range(0, n, batch):
    logits, cls = fn(params, data["rgb"][i:i + batch], data["depth"][i:i + batch])
    preds.append(np.asarray(logits) > 0)
    classes.append(np.asarray(cls).argmax(-1))
  pred, cls = np.concatenate(preds), np.concatenate(classes)
  return {**mask_metrics(pred, data["mask"][:n]),
          "class_accuracy": float((cls == data["label"][:n]).mean())}


# ------------------------------------------------------------------ the run
FINAL_LR_SHARE = 0.02
"""The cosine decay ends at this share of ``train.learning_rate``."""


def learning_rate(t: seg_config.SegTrainConfig, step: int, elapsed_s: float) -> float:
  """Linear warm-up over ``warmup_steps``, then a cosine to ``FINAL_LR_SHARE`` of the peak at
  the end of the run: ``steps``, or ``time_budget_s`` of wall time if that comes first."""
  if step <= t.warmup_steps:
    return t.learning_rate * step / max(t.warmup_steps, 1)
  progress = (step - t.warmup_steps) / max(t.steps - t.warmup_steps, 1)
  if t.time_budget_s:
    progress = max(progress, elapsed_s / t.time_budget_s)
  cosine = 0.5 * (1.0 + np.cos(np.pi * min(progress, 1.0)))
  return float(t.learning_rate * (FINAL_LR_SHARE + (1.0 - FINAL_LR_SHARE) * cosine))


def warm_start(source, params, opt_state=None):
  """Trained weights in the structure of ``params``: from a train-seg run directory (its
  latest checkpoint, restored beside the trainer's ``opt_state``) or from an exported
  ``handle_seg.npz`` (validated as the robot loads it). ``ValueError`` naming the source when
  there are none or they belong to another model."""
  source = pathlib.Path(source)
  if source.suffix == ".npz":
    return _params_from_export(source, params)
  from agents.checkpoint import Checkpointer
  checkpoints = source / "checkpoints"
  if not checkpoints.is_dir():
    raise ValueError(f"train.init_from {source}: no checkpoints/ there (a train-seg run "
                     "directory or an exported .npz is needed)")
  ckpt = Checkpointer(checkpoints)
  try:
    if ckpt.latest_step() is None:
      raise ValueError(f"train.init_from {source}: its checkpoints/ holds no checkpoint")
    restored, _ = ckpt.restore({"params": params, "opt_state": opt_state, "step": 0})
  finally:
    ckpt.close()
  return restored["params"]


def _params_from_export(path, params):
  """The file's layers in ``params``; refinement layers the file lacks keep their (identity)
  initialisation."""
  model = seg.HandleSegmenter.load(path)
  p = params["params"]
  extra = sorted(set(model.layers) - set(p))
  if extra:
    raise ValueError(f"train.init_from {path}: the file has layers {extra} this [model] has not "
                     "(model.refine_width = 0?)")
  wrong = {name: (model.layers[name][0].shape, p[name]["kernel"].shape) for name in model.layers
           if model.layers[name][0].shape != p[name]["kernel"].shape}
  if wrong:
    raise ValueError(f"train.init_from {path}: its layers (file, this [model]) differ: {wrong}")
  loaded = {name: {"kernel": jnp.asarray(k), "bias": jnp.asarray(b)}
            for name, (k, b) in model.layers.items()}
  return {"params": {name: loaded.get(name, p[name]) for name in p}}


def trainable_layers(cfg: seg_config.SegExperimentConfig) -> tuple[str, ...]:
  """The layers ``train.trainable`` lets learn."""
  if cfg.train.trainable == "refine":
    return seg.REFINE_LAYERS
  if cfg.train.trainable == "class_head":
    return seg.CLASS_HEAD
  return cfg.model.layer_names()


def _part(params, names):
  return {"params": {n: params["params"][n] for n in names}}


def _rest(params, names):
  return {"params": {n: v for n, v in params["params"].items() if n not in names}}


def _join(a, b):
  return {"params": {**a["params"], **b["params"]}}


def train(cfg: seg_config.SegExperimentConfig, out, log=print, data=None) -> dict:
  """Train and export; ``data`` = (training split, held-out split) instead of rendering."""
  from agents.checkpoint import Checkpointer
  from mjxdoor.seg import export as seg_export
  out = pathlib.Path(out)
  out.mkdir(parents=True, exist_ok=True)
  (out / "config.toml").write_text(seg_config.dumps(cfg))
  d, t = cfg.data, cfg.train
  net = SegNet(cfg.model)
  h, w = seg.IMAGE_SHAPE
  params = net.init(jax.random.PRNGKey(t.seed), jnp.zeros((1, h // seg.PATCH, w // seg.PATCH,
                                                           seg.PATCH ** 2 * seg.INPUT_CHANNELS)))
  # The rate is set from the host each step (learning_rate below): it follows the clock
  # as well as the step count, which a step-indexed optax schedule cannot.
  opt = optax.inject_hyperparams(optax.adamw)(learning_rate=0.0, weight_decay=t.weight_decay)
  learns = trainable_layers(cfg)
  opt_state = opt.init(_part(params, learns))
  if t.init_from:  # trained weights, a fresh optimiser and schedule (checked before rendering)
    params = warm_start(t.init_from, params, opt_state)
    opt_state = opt.init(_part(params, learns))
  if data is None:
    data = (dataset.load_split(dataset.TRAIN, d.train_images, d.seed, d.cache_dir, log, d.workers),
            dataset.load_split(dataset.HELDOUT, d.heldout_images,
                               d.seed + dataset.HELDOUT_SEED_OFFSET, d.cache_dir, log, d.workers))
  train_data, heldout = data
  loss_fn = make_loss(net, t)
  # Only the learning layers are differentiated and updated; the rest enter as constants.
  grad_fn = jax.value_and_grad(
      lambda learning, held, *batch: loss_fn(_join(learning, held), *batch), has_aux=True)

  @jax.jit
  def step_fn(params, opt_state, lr, rgb, depth, mask, label):
    opt_state.hyperparams["learning_rate"] = lr
    learning, held = _part(params, learns), _rest(params, learns)
    (_, aux), grads = grad_fn(learning, held, rgb, depth, mask, label)
    updates, opt_state = opt.update(grads, opt_state, learning)
    return _join(optax.apply_updates(learning, updates), held), opt_state, aux

  ckpt = Checkpointer(out / "checkpoints", max_to_keep=2)
  rng = np.random.default_rng(t.seed)
  rows, start, step = [], time.perf_counter(), 0
  n = len(train_data["rgb"])
  kept = None
  if t.trainable == "class_head":  # its own loop, on pooled features (seg/class_head.py)
    params, rows, kept = class_head.fit(net, params, train_data, t, log)
    step = t.steps
  else:
    for step in range(1, t.steps + 1):
      idx = rng.choice(n, t.batch_size, replace=False)
      rgb, depth, mask, label = crops(train_data, idx, t.crop, t.crop_on_handle, rng)
      if t.flip:
        flip = rng.uniform(size=t.batch_size) < 0.5
        rgb = np.where(flip[:, None, None, None], rgb[:, :, ::-1], rgb)
        depth = np.where(flip[:, None, None], depth[:, :, ::-1], depth)
        mask = np.where(flip[:, None, None], mask[:, :, ::-1], mask)
      if t.grey_fraction or t.brightness_jitter:
        rgb = jitter_colours(rgb, rng, t.grey_fraction, t.brightness_jitter)
      lr = learning_rate(t, step, time.perf_counter() - start)
      params, opt_state, aux = step_fn(params, opt_state, np.float32(lr), rgb, depth, mask, label)
      if step % 25 == 0 or step in (1, t.steps):
        values = {k: float(v) for k, v in aux.items()}  # waits for the step: then the clock
        row = {"step": step, "wall_s": round(time.perf_counter() - start, 1), "lr": lr, **values}
        rows.append(row)
        log(f"step {step:5d}  {row['wall_s']:6.0f} s  loss {row['loss']:.4f}  dice {row['dice']:.3f}"
            f"  class {row['class_ce']:.3f}")
      over = t.time_budget_s and time.perf_counter() - start >= t.time_budget_s
      if (t.eval_every and step % t.eval_every == 0) and step < t.steps and not over:
        ev = evaluate_flax(net, params, heldout, t.eval_images)
        rows.append({"step": step, "wall_s": round(time.perf_counter() - start, 1),
                     **{f"heldout_{k}": v for k, v in ev.items()}})
        log(f"held-out ({ev['views']} with a handle): IoU {ev['iou_mean']:.3f} "
            f"(pooled {ev['iou_pooled']:.3f}), class accuracy {ev['class_accuracy']:.3f}")
      if step % t.checkpoint_every == 0 or over:
        ckpt.save(step, {"params": params, "opt_state": opt_state, "step": step})
      if over:
        log(f"time budget of {t.time_budget_s:.0f} s reached at step {step}")
        break
  train_s = time.perf_counter() - start
  if ckpt.latest_step() != step:
    ckpt.save(step, {"params": params, "opt_state": opt_state, "step": step})
  ckpt.close()
  final = evaluate_flax(net, params, heldout)
  _write_metrics(out / "metrics.csv", rows)
  losses = [r["loss"] for r in rows if "loss" in r]
  result = {"steps": step, "train_s": round(train_s, 1), "heldout": final,
            "loss_first": losses[0], "loss_last": losses[-1],
            "train_images": n, "heldout_images": len(heldout["rgb"])}
  if kept is not None:
    result["class_head_step_kept"] = kept
  (out / "eval.json").write_text(json.dumps(result, indent=1))
  path = seg_export.write(out / "handle_seg.npz", params, cfg,
                          {"experiment": cfg.name, "run_dir": str(out), "step": step,
                           "train_s": round(train_s, 1), "heldout": final})
  result["export"] = str(path)
  return result


def _write_metrics(path, rows):
  keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in ("step", "wall_s"), k))
  with open(path, "w", newline="", encoding="utf-8") as f:
    w = csv.DictWriter(f, keys)
    w.writeheader()
    w.writerows(rows)
