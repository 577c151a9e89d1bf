"""The segmentation network in flax: the training twin of ``mjxdoor.onboard.segmentation``.

Layer names, kernel sizes, strides and wiring come from ``segmentation.ARCHITECTURE`` (one
definition); the widths from ``SegNetConfig``. A test checks the numpy forward pass equals
this one.
"""
from __future__ import annotations

from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp

from mjxdoor.onboard import segmentation as seg


@dataclass(frozen=True)
class SegNetConfig:
  """Channel widths of the encoder–decoder."""

  width1: int = 24
  """Channels at the cell resolution (80×60 for 320×240): stem, enc1, dec1."""
  width2: int = 48
  """Channels at half the cell resolution: down2, enc2, dec2."""
  width3: int = 64
  """Channels at a quarter of the cell resolution: down3, enc3."""
  fuse_width: int = 32
  """Channels of the 1×1 layer that joins the decoder with each cell's raw pixels."""
  class_hidden: int = 32
  """Hidden units of the class head."""
  refine_width: int = 16
  """Channels of the pixel refinement's two hidden layers (``segmentation.REFINE``); 0: none
  (the cell network's mask as it is, as in schema-1 files)."""

  def __post_init__(self):
    if min(self.width1, self.width2, self.width3, self.fuse_width, self.class_hidden) < 1:
      raise ValueError("network widths must be positive")
    if self.refine_width < 0:
      raise ValueError(f"model.refine_width must be >= 0 (0: no refinement), got {self.refine_width}")

  def layer_names(self) -> tuple[str, ...]:
    """The network's layers, as the export names them."""
    return seg.LAYERS + (seg.REFINE_LAYERS if self.refine_width else ())

  def widths(self) -> dict:
    w1, w2, w3 = self.width1, self.width2, self.width3
    return {"stem": w1, "enc1": w1, "down2": w2, "enc2": w2, "down3": w3, "enc3": w3,
            "dec2": w2, "dec1": w1, "fuse": self.fuse_width, "head": seg.PATCH * seg.PATCH}


def _up2(x):
  return jnp.repeat(jnp.repeat(x, 2, axis=-3), 2, axis=-2)


class SegNet(nn.Module):
  """Preprocessed cells (N, h, w, PATCH²·6) → mask logits (N, H, W), class logits (N, 4);
  the mask refined at full resolution when ``refine_width`` > 0 (over the whole frame; the
  robot refines near the handle only, which gives the same logits there)."""

  config: SegNetConfig = SegNetConfig()

  @nn.compact
  def __call__(self, x):
    widths = self.config.widths()
    out = {"input": x}
    for name, _, k, stride, src in seg.ARCHITECTURE:
      inp = seg._input(out, src, _up2, jnp)
      y = nn.Conv(widths[name], (k, k), strides=(stride, stride),
                  padding=((k // 2, k // 2), (k // 2, k // 2)), name=name)(inp)
      out[name] = y if name == "head" else nn.relu(y)
    # The class loss does not shape the mask: its pooling weights are held fixed.
    pooled = jnp.concatenate([out["enc3"].max((1, 2)), out["dec2"].max((1, 2)),
                              seg.mask_pool(out["fuse"], jax.lax.stop_gradient(out["head"]), jnp)],
                             axis=-1)
    self.sow("intermediates", "pooled", pooled)  # the class head's input (seg/class_head.py)
    h = nn.relu(nn.Dense(self.config.class_hidden, name="cls_hidden")(pooled))
    cls = nn.Dense(len(seg.CLASSES), name="cls_out")(h)
    mask = seg.depth_to_space(out["head"], seg.PATCH, jnp)
    if self.config.refine_width:
      y = seg.refine_input(seg.cells_to_pixels(x, seg.PATCH, jnp), mask, jnp)
      k, pad = seg.REFINE_KERNEL, seg.REFINE_KERNEL // 2
      for name, _ in seg.REFINE:
        last = name == "refine_out"
        # The last layer starts at zero: a refinement added to a trained cell network
        # begins as the identity.
        y = nn.Conv(1 if last else self.config.refine_width, (k, k), padding=((pad, pad), (pad, pad)),
                    kernel_init=nn.initializers.zeros if last else nn.initializers.lecun_normal(),
                    name=name)(y)
        y = y if last else nn.relu(y)
      mask = mask + y[..., 0]
    return mask, cls


def apply_images(net: SegNet, params, rgb, depth):
  """The network on raw images (N, H, W, 3) uint8 / (N, H, W) m, preprocessing included."""
  return net.apply(params, seg.preprocess(rgb, depth, jnp))
