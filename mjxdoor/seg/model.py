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

  def __post_init__(self):
    if min(self.width1, self.width2, self.width3, self.fuse_width, self.class_hidden) < 1:
      raise ValueError("network widths must be positive")

  def widths(self) -> dict:
    w1, w2, w3 = self.width1, self.width2, self.width3
    return {"stem": w1, "enc1": w1, "down2": w2, "enc2": w2, "down3": w3, "enc3": w3,
            "dec2": w2, "dec1": w1, "fuse": self.fuse_width, "head": seg.PATCH * seg.PATCH}


def _up2(x):
  return jnp.repeat(jnp.repeat(x, 2, axis=-3), 2, axis=-2)


class SegNet(nn.Module):
  """Preprocessed cells (N, h, w, PATCH²·6) → mask logits (N, H, W), class logits (N, 4)."""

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
    h = nn.relu(nn.Dense(self.config.class_hidden, name="cls_hidden")(pooled))
    cls = nn.Dense(len(seg.CLASSES), name="cls_out")(h)
    return seg.depth_to_space(out["head"], seg.PATCH, jnp), cls


def apply_images(net: SegNet, params, rgb, depth):
  """The network on raw images (N, H, W, 3) uint8 / (N, H, W) m, preprocessing included."""
  return net.apply(params, seg.preprocess(rgb, depth, jnp))
