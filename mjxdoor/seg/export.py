"""The trained segmentation network as one validated ``.npz`` (``docs/EXPORT.md``).

Same style as the policy file: float32 kernels and biases by layer name, a JSON ``metadata``
record naming format, schema version, the input definition, classes, architecture and
provenance, and a SHA-256 checksum over the metadata and arrays (``mjxdoor.onboard.npzfile``).
"""
from __future__ import annotations

import dataclasses
import datetime
import pathlib

import numpy as np

from mjxdoor.onboard import segmentation as seg
from mjxdoor.onboard import npzfile


def layer_arrays(params) -> dict:
  p = params["params"]
  arrays = {}
  for name in seg.LAYERS + tuple(n for n in seg.REFINE_LAYERS if n in p):
    arrays[f"{name}_kernel"] = np.asarray(p[name]["kernel"], np.float32)
    arrays[f"{name}_bias"] = np.asarray(p[name]["bias"], np.float32)
  return arrays


def metadata(arrays: dict, cfg, provenance: dict) -> dict:
  from mjxdoor.provenance import commit as code_commit
  return {
      "format": seg.FORMAT, "schema_version": seg.SCHEMA_VERSION,
      "input": {"height": seg.IMAGE_SHAPE[0], "width": seg.IMAGE_SHAPE[1], "patch": seg.PATCH,
                "channels": seg.INPUT_CHANNELS, "depth_max": seg.DEPTH_MAX,
                "relief_radius": seg.RELIEF_RADIUS, "relief_gain": seg.RELIEF_GAIN,
                "rgb": "uint8 0..255, (H, W, 3)", "depth": "metres along the optical axis, (H, W)"},
      "classes": list(seg.CLASSES),
      "architecture": [{"name": n, "kind": k, "kernel": s, "stride": st, "input": i}
                       for n, k, s, st, i in seg.ARCHITECTURE],
      "class_head": {"layers": list(seg.CLASS_HEAD),
                     "input": "concat(max(enc3), max(dec2), mask_pool(fuse, head)) over the cells"},
      "refine": ({"layers": [{"name": n, "input": i} for n, i in seg.REFINE],
                  "kernel": seg.REFINE_KERNEL, "logit_clip": seg.REFINE_LOGIT_CLIP,
                  "logit_scale": seg.REFINE_LOGIT_SCALE, "margin": seg.REFINE_MARGIN,
                  "input": "concat(pixel features (H, W, 6), clip(mask logit, ±logit_clip) · logit_scale)",
                  "output": "mask logit + refine_out"} if "refine_out_kernel" in arrays else None),
      "activation": "relu",
      "outputs": {"mask": "logit per pixel, > 0 is handle", "class": "logits over classes"},
      "decision": {"min_mask_pixels": seg.MIN_MASK_PIXELS, "min_confidence": seg.MIN_CONFIDENCE},
      "model": dataclasses.asdict(cfg.model) if cfg is not None else {},
      "provenance": {**provenance, "commit": code_commit(),
                     "date": datetime.datetime.now(datetime.timezone.utc).isoformat()},
  }


def write(path, params, cfg, provenance: dict) -> pathlib.Path:
  """Write atomically (a reader never sees half a file)."""
  arrays = layer_arrays(params)
  meta = metadata(arrays, cfg, provenance)
  return npzfile.write(path, meta, arrays)
