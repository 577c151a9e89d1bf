"""The learned handle segmentation on the robot: load, validate, predict — numpy only.

``HandleSegmenter.load(path)`` reads the exported network (``docs/EXPORT.md``, "The handle
segmentation file") and refuses a malformed, truncated or mismatched file with
``SegmentationFileError``; ``predict(rgb, depth)`` gives the handle's pixel mask at the full
camera resolution, its class (``lever``/``knob``/``bar``, or ``none``) and a confidence. An
image the network cannot be trusted on (black, saturated, non-finite, mostly without depth)
is "no handle" before the network runs, so ST1 never turns it into a pose.

The network (trained in ``mjxdoor.seg``): the RGB-D image → ``preprocess`` (6 channels at
full resolution, then space-to-depth by ``PATCH``: 80×60 cells of 96 numbers for 320×240) →
a small encoder–decoder over the cells (``ARCHITECTURE``) → ``PATCH``² mask logits per cell,
put back to one logit per pixel, and a class head on the pooled encoder features; then, in
a file of schema 2 that has it, the pixel refinement (``REFINE``): three 3×3 convolutions at
full resolution that correct each logit from the pixels around it. The same ``preprocess``
(``xp`` = numpy or jax.numpy) feeds training.
"""
from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

from mjxdoor.onboard import npzfile

FORMAT = "mjxdoor-handle-seg"
SCHEMA_VERSION = 2
"""Written by this code: the cell network, and the pixel refinement when the model has one."""
READABLE_SCHEMA_VERSIONS = (1, 2)
"""1: the cell network alone (files before the refinement); 2: refinement optional."""
CLASSES = ("none", "lever", "knob", "bar")
"""Class head outputs, in order; ``none`` = no usable handle in view."""
IMAGE_SHAPE = (240, 320)
"""(height, width) of the camera images the network takes (the wrist camera's)."""
PATCH = 4
"""Space-to-depth factor: the network runs on (H/PATCH, W/PATCH) cells."""
INPUT_CHANNELS = 6
"""Per pixel: RGB, depth, depth relief, depth validity (``preprocess``)."""
DEPTH_MAX = 4.0
"""Depth beyond this (m), and missing depth, reads as this."""
RELIEF_RADIUS = 6
"""Half-width (pixels) of the box whose mean depth the relief channel subtracts."""
RELIEF_GAIN = 10.0
"""Relief channel = clip(GAIN · (local mean depth − depth), −1, 1): a handle 6 cm proud of
its door reads about 0.6."""
MIN_MASK_PIXELS = 20
"""A handle mask smaller than this (after keeping its largest blob) is "no handle"; the
generator labels views with fewer visible handle pixels as ``none`` too."""
MIN_CONFIDENCE = 0.5
"""A class probability below this is "no handle"."""

# (name, kind, kernel size, stride, input): the encoder–decoder over the cells. "cat:a+b"
# is the channel concatenation of a (upsampled ×2, nearest) and b; "join:a+b" of a and b at
# the same resolution. ``fuse`` sees each cell's raw pixels again, so the mask can follow a
# handle's edge within a cell.
ARCHITECTURE = (
    ("stem", "conv", 1, 1, "input"),
    ("enc1", "conv", 3, 1, "stem"),
    ("down2", "conv", 3, 2, "enc1"),
    ("enc2", "conv", 3, 1, "down2"),
    ("down3", "conv", 3, 2, "enc2"),
    ("enc3", "conv", 3, 1, "down3"),
    ("dec2", "conv", 3, 1, "cat:enc3+enc2"),
    ("dec1", "conv", 3, 1, "cat:dec2+enc1"),
    ("fuse", "conv", 1, 1, "join:dec1+input"),
    ("head", "conv", 1, 1, "fuse"),          # no ReLU: PATCH² mask logits per cell
)
CLASS_HEAD = ("cls_hidden", "cls_out")
"""Dense layers (ReLU between, logits out) on [max(enc3), max(dec2), the mask-weighted mean of
``fuse``] over the image: max and mask-weighted pooling, so that a handle reads the same in a
training crop and in the whole frame, and a small one is not averaged away."""
LAYERS = tuple(a[0] for a in ARCHITECTURE) + CLASS_HEAD

# The pixel refinement (optional; schema 2): (name, input), each a 3×3 convolution at full
# resolution, ReLU except ``refine_out``, whose one channel is added to the cell network's
# mask logit. The cell network decides a pixel from its own 4×4 cell; at the edge of a far
# handle a few dozen pixels across that is most of the mask, and the refinement lets each
# pixel see its neighbours in the next cells.
REFINE = (("refine1", "refine_input"), ("refine2", "refine1"), ("refine_out", "refine2"))
REFINE_KERNEL = 3
REFINE_LOGIT_CLIP = 8.0
"""The cell network's logit enters the refinement clipped to ±this, ..."""
REFINE_LOGIT_SCALE = 0.25
"""... and times this (about the input channels' range)."""
REFINE_MARGIN = 8
"""The robot refines only the box of the cell network's handle blob grown by this many
pixels (plus the ``REFINE_CONTEXT`` its convolutions read): the handle is looked for there."""
REFINE_CONTEXT = len(REFINE) * (REFINE_KERNEL // 2)
"""Pixels each side a refined logit depends on."""
REFINE_LAYERS = tuple(name for name, _ in REFINE)


class SegmentationFileError(ValueError):
  """The segmentation file cannot be used as it is."""


# ------------------------------------------------------------------ preprocessing (xp)
def _box_mean(d, radius: int, xp):
  """Mean over a (2r+1)² box, edge-padded; sums of shifted slices (exact in float32)."""
  k = 2 * radius + 1
  for axis in (-2, -1):
    pad = [(0, 0)] * d.ndim
    pad[axis] = (radius, radius)
    p = xp.pad(d, pad, mode="edge")
    n = d.shape[axis]
    acc = 0.0
    for i in range(k):
      acc = acc + (p[..., i:i + n, :] if axis == -2 else p[..., i:i + n])
    d = acc / k
  return d


def space_to_depth(x, patch: int, xp):
  """(..., H, W, C) → (..., H/p, W/p, p·p·C), each cell's pixels row by row, channels last."""
  *lead, h, w, c = x.shape
  x = x.reshape(*lead, h // patch, patch, w // patch, patch, c)
  x = xp.moveaxis(x, -4, -3)  # (..., H/p, W/p, p, p, C)
  return x.reshape(*lead, h // patch, w // patch, patch * patch * c)


def depth_to_space(x, patch: int, xp):
  """(..., h, w, p·p) → (..., h·p, w·p): the inverse of ``space_to_depth`` for one channel."""
  *lead, h, w, _ = x.shape
  x = x.reshape(*lead, h, w, patch, patch)
  x = xp.moveaxis(x, -2, -3)  # (..., h, p, w, p)
  return x.reshape(*lead, h * patch, w * patch)


def cells_to_pixels(x, patch: int, xp):
  """(..., h, w, p·p·C) → (..., h·p, w·p, C): the inverse of ``space_to_depth``."""
  *lead, h, w, pc = x.shape
  c = pc // (patch * patch)
  x = x.reshape(*lead, h, w, patch, patch, c)
  x = xp.moveaxis(x, -3, -4)  # (..., h, p, w, p, C)
  return x.reshape(*lead, h * patch, w * patch, c)


def preprocess(rgb, depth, xp=np):
  """Network input (..., H/PATCH, W/PATCH, PATCH²·6) float32 from RGB (..., H, W, 3) in
  0..255 and depth (..., H, W) in m: ``pixel_features`` by cells."""
  return space_to_depth(pixel_features(rgb, depth, xp), PATCH, xp)


def refine_input(pixels, coarse, xp):
  """The refinement's input (..., H, W, 7): the 6 pixel features and the cell network's
  mask logit (clipped and scaled)."""
  c = xp.clip(coarse, -REFINE_LOGIT_CLIP, REFINE_LOGIT_CLIP) * REFINE_LOGIT_SCALE
  return xp.concatenate([pixels, c[..., None]], axis=-1)


def pixel_features(rgb, depth, xp=np):
  """The 6 input channels (..., H, W, 6) float32 from RGB (..., H, W, 3) in 0..255 and depth
  (..., H, W) in m. Non-finite RGB reads 0, missing depth ``DEPTH_MAX``."""
  rgb = xp.asarray(rgb).astype(xp.float32)
  rgb = xp.where(xp.isfinite(rgb), rgb, 0.0) / 255.0 - 0.5
  depth = xp.asarray(depth).astype(xp.float32)
  valid = xp.isfinite(depth) & (depth > 0)
  d = xp.where(valid, xp.clip(depth, 0.0, DEPTH_MAX), DEPTH_MAX)
  relief = xp.clip(RELIEF_GAIN * (_box_mean(d, RELIEF_RADIUS, xp) - d), -1.0, 1.0)
  return xp.concatenate([rgb, (d / DEPTH_MAX - 0.5)[..., None], relief[..., None],
                         valid.astype(xp.float32)[..., None] - 0.5], axis=-1)


def unusable(rgb, depth) -> str:
  """Why an image must not be segmented ("" when it may): non-finite colour, too little
  depth, black or saturated."""
  rgb = np.asarray(rgb, np.float32)
  if not np.all(np.isfinite(rgb)):
    return "non-finite RGB values"
  depth = np.asarray(depth, np.float32)
  valid = np.isfinite(depth) & (depth > 0)
  if valid.mean() < 0.5:
    return f"only {100 * valid.mean():.0f}% of the pixels have depth"
  luma = rgb.mean(-1)
  if luma.mean() < 8:
    return "image too dark (black)"
  if (luma > 250).mean() > 0.5:
    return "image saturated"
  return ""


# ------------------------------------------------------------------ the numpy network
def _conv(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int) -> np.ndarray:
  """(H, W, C) ⊛ (k, k, C, O) with zero padding k//2 — flax ``Conv(padding=k//2)``."""
  k, _, c, o = w.shape
  if k == 1:
    y = x[::stride, ::stride] @ w[0, 0]
    return y + b
  p = k // 2
  xp = np.pad(x, ((p, p), (p, p), (0, 0)))
  ho = (x.shape[0] + 2 * p - k) // stride + 1
  wo = (x.shape[1] + 2 * p - k) // stride + 1
  cols = np.concatenate([xp[i:i + stride * (ho - 1) + 1:stride, j:j + stride * (wo - 1) + 1:stride]
                         for i in range(k) for j in range(k)], axis=-1)
  return (cols.reshape(-1, k * k * c) @ w.reshape(k * k * c, o)).reshape(ho, wo, o) + b


def _up2(x: np.ndarray) -> np.ndarray:
  return x.repeat(2, axis=0).repeat(2, axis=1)


def _input(out: dict, src: str, up2, xp):
  """A layer's input from the outputs so far (``ARCHITECTURE``'s notation)."""
  kind, _, names = src.partition(":")
  if not names:
    return out[src]
  a, b = names.split("+")
  return xp.concatenate([up2(out[a]) if kind == "cat" else out[a], out[b]], axis=-1)


def forward(layers: dict, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Mask logits (H, W) and class logits (len(CLASSES),) for one preprocessed input."""
  out = {"input": x}
  for name, _, _, stride, src in ARCHITECTURE:
    inp = _input(out, src, _up2, np)
    w, bias = layers[name]
    y = _conv(inp, w, bias, stride)
    out[name] = y if name == "head" else np.maximum(y, 0.0)
  pooled = np.concatenate([out["enc3"].max((0, 1)), out["dec2"].max((0, 1)),
                           mask_pool(out["fuse"], out["head"], np)])
  w, b = layers["cls_hidden"]
  h = np.maximum(pooled @ w + b, 0.0)
  w, b = layers["cls_out"]
  return depth_to_space(out["head"], PATCH, np), h @ w + b


def refine(layers: dict, pixels: np.ndarray, coarse: np.ndarray) -> np.ndarray:
  """Refined mask logits (h, w) of a window: its pixel features (h, w, 6) and cell-network
  logits (h, w). Zero padding at the window's edge, as at the image's: a window that stops
  ``REFINE_CONTEXT`` pixels short of the image edge is exact only that far inside."""
  y = refine_input(pixels, coarse, np)
  for name, _ in REFINE:
    w, b = layers[name]
    y = _conv(y, w, b, 1)
    if name != "refine_out":
      y = np.maximum(y, 0.0)
  return coarse + y[..., 0]


def mask_pool(features, head, xp):
  """Mean of the cell features (..., h, w, C) weighted by each cell's mask probability (the
  sigmoid of its largest sub-pixel logit): (..., C)."""
  # The tanh form of the sigmoid: exp(-x) overflows for the strongly negative logits of
  # background cells.
  weight = 0.5 * (1.0 + xp.tanh(0.5 * head.max(-1, keepdims=True)))
  return (weight * features).sum((-3, -2)) / (weight.sum((-3, -2)) + 1e-3)


def largest_blob(mask: np.ndarray, patch: int = PATCH) -> np.ndarray:
  """The mask's pixels in its largest 8-connected group of PATCH×PATCH cells (by pixels):
  a stray false blob elsewhere in the image must not pull the handle's centroid."""
  h, w = mask.shape
  counts = mask.reshape(h // patch, patch, w // patch, patch).sum((1, 3))
  todo = {(int(r), int(c)) for r, c in zip(*np.nonzero(counts))}
  best, best_pixels = set(), 0
  while todo:
    seed = todo.pop()
    group, stack = {seed}, [seed]
    while stack:
      r, c = stack.pop()
      for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
          n = (r + dr, c + dc)
          if n in todo:
            todo.remove(n)
            group.add(n)
            stack.append(n)
    pixels = sum(int(counts[g]) for g in group)
    if pixels > best_pixels:
      best, best_pixels = group, pixels
  keep = np.zeros_like(counts, bool)
  for g in best:
    keep[g] = True
  return mask & keep.repeat(patch, 0).repeat(patch, 1)


@dataclass(frozen=True)
class Segmentation:
  mask: np.ndarray      # (H, W) bool, the handle's pixels (all False for no handle)
  handle_class: str     # one of CLASSES
  confidence: float     # the class head's probability of handle_class
  reason: str = ""      # why there is no handle ("" when there is one)

  @property
  def found(self) -> bool:
    return self.handle_class != "none"


class HandleSegmenter:
  """The exported segmentation network: ``predict(rgb, depth)`` → ``Segmentation``."""

  def __init__(self, layers: dict, metadata: dict):
    self.layers, self.metadata = layers, metadata

  @classmethod
  def load(cls, path) -> "HandleSegmenter":
    arrays, meta = npzfile.read(path, FORMAT, READABLE_SCHEMA_VERSIONS, SegmentationFileError,
                                "segmentation")
    inp = meta.get("input", {})
    expected = {"height": IMAGE_SHAPE[0], "width": IMAGE_SHAPE[1], "patch": PATCH,
                "channels": INPUT_CHANNELS, "depth_max": DEPTH_MAX,
                "relief_radius": RELIEF_RADIUS, "relief_gain": RELIEF_GAIN}
    wrong = {k: inp.get(k) for k, v in expected.items() if inp.get(k) != v}
    if wrong:
      raise SegmentationFileError(f"{path}: input {wrong} does not match this runtime's {expected}")
    if tuple(meta.get("classes", ())) != CLASSES:
      raise SegmentationFileError(f"{path}: classes {meta.get('classes')}, expected {list(CLASSES)}")
    refine_meta = meta.get("refine") if meta.get("schema_version") >= 2 else None
    if refine_meta is not None and not isinstance(refine_meta, dict):
      raise SegmentationFileError(f"{path}: metadata 'refine' must be an object or null")
    refined = refine_meta is not None
    if refined:
      expected = {"kernel": REFINE_KERNEL, "logit_clip": REFINE_LOGIT_CLIP,
                  "logit_scale": REFINE_LOGIT_SCALE}
      wrong = {k: refine_meta.get(k) for k, v in expected.items() if refine_meta.get(k) != v}
      if wrong:
        raise SegmentationFileError(f"{path}: refine {wrong} does not match this runtime's {expected}")
    names = LAYERS + (REFINE_LAYERS if refined else ())
    missing = [f"{n}_{p}" for n in names for p in ("kernel", "bias") if f"{n}_{p}" not in arrays]
    if missing:
      raise SegmentationFileError(f"{path}: missing arrays {missing}")
    for name, a in arrays.items():
      if a.dtype != np.float32 or not np.all(np.isfinite(a)):
        raise SegmentationFileError(f"{path}: array {name!r} must be finite float32")
    layers = {n: (arrays[f"{n}_kernel"], arrays[f"{n}_bias"]) for n in names}
    _check_shapes(path, layers)
    return cls(layers, meta)

  @property
  def refined(self) -> bool:
    """Whether the file has the pixel refinement (``REFINE``)."""
    return "refine_out" in self.layers

  def logits(self, rgb, depth) -> tuple[np.ndarray, np.ndarray]:
    """Raw network outputs over the whole frame: mask logits (H, W), refined where the file
    has the refinement, and class logits (4,)."""
    pixels = pixel_features(rgb, depth, np)
    coarse, class_logits = forward(self.layers, space_to_depth(pixels, PATCH, np))
    if self.refined:
      return refine(self.layers, pixels, coarse), class_logits
    return coarse, class_logits

  def _refined_mask(self, pixels, coarse, blob) -> np.ndarray:
    """The refined mask near the cell network's handle blob: its box grown by
    ``REFINE_MARGIN``, computed on that box plus ``REFINE_CONTEXT`` (so equal there to
    refining the whole frame); nothing outside the box."""
    h, w = blob.shape
    rows, cols = np.nonzero(blob)
    r0, r1 = max(rows.min() - REFINE_MARGIN, 0), min(rows.max() + 1 + REFINE_MARGIN, h)
    c0, c1 = max(cols.min() - REFINE_MARGIN, 0), min(cols.max() + 1 + REFINE_MARGIN, w)
    a0, a1 = max(r0 - REFINE_CONTEXT, 0), min(r1 + REFINE_CONTEXT, h)
    b0, b1 = max(c0 - REFINE_CONTEXT, 0), min(c1 + REFINE_CONTEXT, w)
    window = refine(self.layers, pixels[a0:a1, b0:b1], coarse[a0:a1, b0:b1])
    mask = np.zeros_like(blob)
    mask[r0:r1, c0:c1] = window[r0 - a0:r1 - a0, c0 - b0:c1 - b0] > 0
    return mask

  def predict(self, rgb, depth) -> Segmentation:
    """The handle's mask, class and confidence in one RGB (H, W, 3) + depth (H, W) frame."""
    rgb, depth = np.asarray(rgb), np.asarray(depth)
    if rgb.shape != (*IMAGE_SHAPE, 3) or depth.shape != IMAGE_SHAPE:
      raise ValueError(f"images must be RGB {(*IMAGE_SHAPE, 3)} and depth {IMAGE_SHAPE}, got "
                       f"{rgb.shape} and {depth.shape}")
    empty = np.zeros(IMAGE_SHAPE, bool)
    why = unusable(rgb, depth)
    if why:
      return Segmentation(empty, "none", 0.0, why)
    pixels = pixel_features(rgb, depth, np)
    mask_logits, class_logits = forward(self.layers, space_to_depth(pixels, PATCH, np))
    p = np.exp(class_logits - class_logits.max())
    p /= p.sum()
    k = int(np.argmax(p))
    conf = float(p[k])
    if k == 0:
      return Segmentation(empty, "none", conf, "the network sees no handle")
    if conf < MIN_CONFIDENCE:
      return Segmentation(empty, "none", conf, f"class confidence {conf:.2f} < {MIN_CONFIDENCE}")
    mask = largest_blob(mask_logits > 0)
    if self.refined and mask.any():
      mask = largest_blob(self._refined_mask(pixels, mask_logits, mask))
    if mask.sum() < MIN_MASK_PIXELS:
      return Segmentation(empty, "none", conf, f"handle mask of {int(mask.sum())} pixels")
    return Segmentation(mask, CLASSES[k], conf)


def _check_shapes(path, layers: dict):
  """Channel counts chain through ``ARCHITECTURE`` and the class head."""
  width = {"input": PATCH * PATCH * INPUT_CHANNELS}
  for name, _, k, _, src in ARCHITECTURE:
    names = src.partition(":")[2]
    cin = sum(width[n] for n in names.split("+")) if names else width[src]
    w, b = layers[name]
    if w.ndim != 4 or w.shape[:3] != (k, k, cin) or b.shape != (w.shape[3],):
      raise SegmentationFileError(f"{path}: layer {name!r} has shape {w.shape}/{b.shape}, "
                                  f"expected ({k}, {k}, {cin}, n)/(n,)")
    width[name] = w.shape[3]
  if width["head"] != PATCH * PATCH:
    raise SegmentationFileError(f"{path}: the mask head gives {width['head']} logits per cell, "
                                f"not {PATCH * PATCH}")
  cin = width["enc3"] + width["dec2"] + width["fuse"]
  for name, cout in (("cls_hidden", None), ("cls_out", len(CLASSES))):
    w, b = layers[name]
    if w.ndim != 2 or w.shape[0] != cin or b.shape != (w.shape[1],) or (
        cout is not None and w.shape[1] != cout):
      raise SegmentationFileError(f"{path}: layer {name!r} has shape {w.shape}/{b.shape}, "
                                  f"expected ({cin}, {cout or 'n'})")
    cin = w.shape[1]
  if "refine_out" in layers:
    cin = INPUT_CHANNELS + 1
    for name, _ in REFINE:
      w, b = layers[name]
      if w.ndim != 4 or w.shape[:3] != (REFINE_KERNEL, REFINE_KERNEL, cin) or b.shape != (w.shape[3],):
        raise SegmentationFileError(f"{path}: layer {name!r} has shape {w.shape}/{b.shape}, "
                                    f"expected ({REFINE_KERNEL}, {REFINE_KERNEL}, {cin}, n)/(n,)")
      cin = w.shape[3]
    if cin != 1:
      raise SegmentationFileError(f"{path}: the refinement gives {cin} logits per pixel, not 1")


# ------------------------------------------------------------------ masks for ST1
SHIPPED_MODEL = pathlib.Path(__file__).resolve().parents[2] / "artifacts" / "handle_seg.npz"
"""The trained network shipped with the code (``artifacts/README.md``)."""
MASK_SOURCES = ("learned", "renderer", "bbox")
"""Where ST1's handle mask comes from: this network; the simulator's ground-truth
segmentation (comparison only); or the filled bounding box of the network's mask (the
paper's box-detector baseline)."""


def bbox_mask(mask: np.ndarray) -> np.ndarray:
  """The mask's bounding box, filled (what a box detector would hand to ST1)."""
  out = np.zeros_like(mask, bool)
  rows, cols = np.nonzero(mask)
  if len(rows):
    out[rows.min():rows.max() + 1, cols.min():cols.max() + 1] = True
  return out


class SegmentedRobot:
  """A robot interface whose ``handle_view`` mask and ``handle_class`` come from the
  segmentation network (``source="learned"``), its mask's bounding box (``"bbox"``), or are
  passed through (``"renderer"``); everything else is the wrapped robot's. With no handle in
  view the mask is empty, so ST1 reports no handle instead of a pose."""

  def __init__(self, robot, segmenter: HandleSegmenter | None, source: str = "learned"):
    if source not in MASK_SOURCES:
      raise ValueError(f"unknown mask source {source!r}; choose one of {list(MASK_SOURCES)}")
    if source != "renderer" and segmenter is None:
      raise ValueError(f"mask source {source!r} needs a segmentation model")
    self._robot, self._segmenter, self.source = robot, segmenter, source
    self.last: Segmentation | None = None
    self._class = ""

  def __getattr__(self, name):
    return getattr(self._robot, name)

  def handle_view(self, *args, **kwargs):
    rgb, depth, mask, k, pose = self._robot.handle_view(*args, **kwargs)
    if self.source == "renderer":
      return rgb, depth, mask, k, pose
    s = self._segmenter.predict(rgb, depth)
    self.last = s
    if s.found:
      self._class = s.handle_class
    return rgb, depth, (s.mask if self.source == "learned" else bbox_mask(s.mask)), k, pose

  def handle_class(self) -> str:
    """The class the network reported for the latest view (the last confident one if the
    handle was not in it), taking a view first if none was taken; raises ``ValueError``
    when it has never seen a handle. Reading it after each ``handle_view`` costs nothing."""
    if self.source == "renderer":
      return self._robot.handle_class()
    if self.last is None:
      self.handle_view()
    if not self._class:
      raise ValueError(f"no handle in view: {self.last.reason}")
    return self._class


def with_masks(robot, source: str | None = None, model=None):
  """``robot`` with ST1's mask and class from ``source``: ``"learned"`` (``model``, a path or a
  ``HandleSegmenter``; default ``SHIPPED_MODEL``), ``"bbox"``, or ``"renderer"`` (``robot``
  itself). ``source=None``: learned when a model is given or shipped, else the renderer's."""
  if source is None:
    source = "learned" if model is not None or SHIPPED_MODEL.exists() else "renderer"
  if source == "renderer":
    return robot
  if model is None:
    model = SHIPPED_MODEL
  if not isinstance(model, HandleSegmenter):
    model = HandleSegmenter.load(model)
  return SegmentedRobot(robot, model, source)
