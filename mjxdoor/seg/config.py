"""The segmentation experiment file (``experiments/seg_handles.toml``): typed and validated.

```toml
[experiment]
name = "seg_handles"
[data]       # SegDataConfig: image counts and seeds of the training and held-out splits
[model]      # mjxdoor.seg.model.SegNetConfig
[train]      # SegTrainConfig
```
Unknown sections or keys and ill-typed values are errors; ``--set section.key=value``
overrides take TOML values, as for ``mjxdoor train`` (both through ``mjxdoor.overrides``).
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

from mjxdoor import experiment as exp
from mjxdoor import overrides
from mjxdoor.seg.model import SegNetConfig

SECTIONS = ("experiment", "data", "model", "train")


@dataclass(frozen=True)
class SegDataConfig:
  """What the generator renders (``mjxdoor.seg.dataset``; ranges: its TRAIN / HELDOUT)."""

  train_images: int = 2400
  """Views in the training split."""
  heldout_images: int = 480
  """Views in the held-out split (ranges the training split never draws)."""
  seed: int = 0
  """Seed of the training split; the held-out split uses ``seed + 1_000_003``."""
  cache_dir: str = "runs/seg_cache"
  """Rendered splits are kept here, keyed by their parameters and the generator's code."""
  render_workers: int = 0
  """Processes that render a split not yet cached (0: one per CPU core). The data do not
  depend on it."""

  def __post_init__(self):
    if self.train_images < 1 or self.heldout_images < 1:
      raise ValueError("data.train_images and data.heldout_images must be positive")
    if self.render_workers < 0:
      raise ValueError(f"data.render_workers must be >= 0 (0: one per core), got {self.render_workers}")

  @property
  def workers(self) -> int:
    return self.render_workers or os.cpu_count() or 1


TRAINABLE = ("all", "refine", "class_head")
"""``train.trainable``: every layer, the pixel refinement alone, or the class head alone
(refitted on whole frames, ``mjxdoor/seg/class_head.py``)."""


@dataclass(frozen=True)
class SegTrainConfig:
  """Optimisation (optax AdamW, warm-up then cosine decay) and bookkeeping."""

  steps: int = 5000
  """Gradient steps."""
  batch_size: int = 16
  learning_rate: float = 3e-3
  warmup_steps: int = 50
  weight_decay: float = 1e-4
  dice_weight: float = 1.0
  """Weight of the soft-Dice term (per image) beside the per-pixel cross-entropy."""
  positive_weight: float = 2.0
  """Cross-entropy weight of handle pixels (they are a few hundred of 76,800)."""
  class_weight: float = 1.0
  """Weight of the class head's cross-entropy."""
  crop: tuple[int, int] = (128, 160)
  """Training crops (height, width; multiples of 4·PATCH); the evaluations use whole frames.
  The network is convolutional and its class head max-pools, so it runs on either."""
  crop_on_handle: float = 0.75
  """Share of crops placed around the handle (the rest anywhere)."""
  flip: bool = True
  """Mirror half the training images left–right (a mirrored door is a door)."""
  grey_fraction: float = 0.0
  """Share of training crops shown in grey (each pixel's luminance in all three channels):
  the network must find handles by shape, relief and brightness, not by the leaf's hue. No
  augmentation here makes a hue, so the held-out hues stay unseen."""
  brightness_jitter: float = 0.0
  """Half-range of a per-crop brightness gain and contrast factor, each uniform in
  [1 − j, 1 + j] (colours scaled alike: hue unchanged)."""
  eval_every: int = 250
  """Steps between held-out evaluations (0: only at the end)."""
  eval_images: int = 160
  """Held-out views used by the evaluations during training (the final one uses all)."""
  checkpoint_every: int = 500
  time_budget_s: float = 0.0
  """Stop after this much training wall time (0: no limit); the step reached is recorded.
  The cosine decay ends at whichever comes first, ``steps`` or this budget, so a run cut
  short by the clock still finishes at the low learning rate."""
  init_from: str = ""
  """A segmentation run directory (the weights of its latest checkpoint) or an exported
  ``handle_seg.npz``: start from those weights, with a fresh optimiser and schedule, rather
  than random ones — a shipped model trained on for longer. Its [model] must be this one's.
  Empty: random weights. An exported file without the pixel refinement starts a model that
  has one from the file's cell network (the refinement then begins as the identity)."""
  trainable: str = "all"
  """Which weights learn: ``all``; ``refine`` (the pixel refinement alone, the cell network
  and class head held as ``init_from`` gives them: a refinement trained onto a shipped model
  in a fraction of the time, which leaves its classes as they were); or ``class_head`` (the
  two dense layers of the class head alone, refitted on the pooled features of whole frames
  and their mirror images; ``eval_every`` steps between checks on held-back training views,
  the best kept)."""
  seed: int = 0

  def __post_init__(self):
    if min(self.steps, self.batch_size, self.eval_images, self.checkpoint_every) < 1:
      raise ValueError("train.steps, batch_size, eval_images and checkpoint_every must be positive")
    if len(self.crop) != 2 or any(c < 16 or c % 16 for c in self.crop):
      raise ValueError(f"train.crop {self.crop} must be two multiples of 16 (height, width)")
    if self.learning_rate <= 0 or self.warmup_steps < 0 or self.eval_every < 0:
      raise ValueError("train.learning_rate must be > 0, warmup_steps and eval_every >= 0")
    if self.trainable not in TRAINABLE:
      raise ValueError(f"train.trainable {self.trainable!r} unknown; choose one of {list(TRAINABLE)}")
    if self.trainable != "all" and not self.init_from:
      raise ValueError(f"train.trainable = {self.trainable!r} needs train.init_from (the trained "
                       "network whose other layers it keeps)")
    if not 0.0 <= self.grey_fraction <= 1.0:
      raise ValueError(f"train.grey_fraction must lie in [0, 1], got {self.grey_fraction}")
    if not 0.0 <= self.brightness_jitter < 1.0:
      raise ValueError(f"train.brightness_jitter must lie in [0, 1), got {self.brightness_jitter}")
    if not self.time_budget_s >= 0:  # also NaN: it would end the cosine at once
      raise ValueError(f"train.time_budget_s must be >= 0 (0: no limit), got {self.time_budget_s}")


@dataclass(frozen=True)
class SegExperimentConfig:
  name: str
  data: SegDataConfig = field(default_factory=SegDataConfig)
  model: SegNetConfig = field(default_factory=SegNetConfig)
  train: SegTrainConfig = field(default_factory=SegTrainConfig)

  def to_dict(self) -> dict:
    return {"experiment": {"name": self.name}, "data": dataclasses.asdict(self.data),
            "model": dataclasses.asdict(self.model), "train": dataclasses.asdict(self.train)}


def load(experiment: str | dict, sets: list[str] = ()) -> SegExperimentConfig:
  """Read a segmentation experiment (a path, a name in experiments/, or a dict)."""
  if isinstance(experiment, dict):
    data, default_name = experiment, "seg"
  else:
    path = exp.resolve_path(experiment)
    data, default_name = overrides.read_toml(path), path.stem
  data = overrides.with_sets(data, sets, SECTIONS)
  meta = data.get("experiment", {})
  unknown = sorted(set(meta) - {"name"})
  if unknown:
    raise ValueError(f"unknown key(s) {unknown} in [experiment]; valid: ['name']")
  cfg = SegExperimentConfig(name=str(meta.get("name", default_name)),
                            data=overrides.build(SegDataConfig, data.get("data", {}), "data"),
                            model=overrides.build(SegNetConfig, data.get("model", {}), "model"),
                            train=overrides.build(SegTrainConfig, data.get("train", {}), "train"))
  if cfg.train.trainable == "refine" and not cfg.model.refine_width:
    raise ValueError("train.trainable = 'refine' needs a refinement: model.refine_width > 0")
  return cfg


def dumps(cfg: SegExperimentConfig) -> str:
  """TOML text of a config (written into the run directory)."""
  return exp.toml_dumps(cfg.to_dict())
