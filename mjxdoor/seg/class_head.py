"""``train.trainable = "class_head"``: refit the class head of a trained network on whole frames.

The network is trained on crops, where a handle cut by the crop's edge is ``none``; the robot
classifies whole frames. With everything below the head held, the head's input (the pooled
features, ``SegNet``'s ``pooled`` intermediate) is computed once per training view and its
mirror image, and the two dense layers are fitted to those by AdamW — seconds per thousand
steps instead of a forward pass of the network per step. The last ``VALIDATION_SHARE`` of
the training views (unmirrored) are held back; the step with the best accuracy on them is
kept (the held-out split is not looked at).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjxdoor.onboard import segmentation as seg

VALIDATION_SHARE = 0.1
"""Share of the training views (the last ones) that choose the step kept."""
HEAD = seg.CLASS_HEAD


def pooled_features(net, params, rgb, depth, batch: int = 32) -> np.ndarray:
  """The class head's input (N, F) for whole frames (N, H, W, 3) / (N, H, W)."""
  fn = _pooled_fn(net)
  return np.concatenate([np.asarray(fn(params, rgb[i:i + batch], depth[i:i + batch]))
                         for i in range(0, len(rgb), batch)])


_POOLED_FNS: dict = {}


def _pooled_fn(net):
  """One jitted feature pass per network (the frames and their mirrors share it)."""
  if net not in _POOLED_FNS:
    _POOLED_FNS[net] = jax.jit(lambda p, r, d: net.apply(
        p, seg.preprocess(r, d, jnp), mutable=["intermediates"])[1]["intermediates"]["pooled"][0])
  return _POOLED_FNS[net]


def head_logits(head, features):
  """``cls_out(relu(cls_hidden(features)))``, as ``SegNet`` and the robot compute it."""
  hidden, out = (head[n] for n in HEAD)
  return jax.nn.relu(features @ hidden["kernel"] + hidden["bias"]) @ out["kernel"] + out["bias"]


def fit(net, params, data: dict, t, log=print) -> tuple[dict, list[dict], int]:
  """(params with the refitted head, metric rows, the step kept) after ``t.steps`` AdamW steps
  of ``t.batch_size`` features (learning rate ``t.learning_rate``, constant)."""
  n = len(data["rgb"])
  n_val = max(int(round(VALIDATION_SHARE * n)), 1)
  if n - n_val < 1:
    raise ValueError(f"train.trainable = 'class_head' needs at least 2 training views (one to "
                     f"fit, one held back); data.train_images gives {n}")
  fit_idx = np.arange(n - n_val)
  log(f"class head: pooled features of {n} views and their mirror images")
  feats = pooled_features(net, params, data["rgb"], data["depth"])
  mirrored = pooled_features(net, params, data["rgb"][fit_idx, :, ::-1],
                             data["depth"][fit_idx, :, ::-1])
  labels = data["label"].astype(np.int32)
  x = np.concatenate([feats[fit_idx], mirrored])
  y = np.concatenate([labels[fit_idx], labels[fit_idx]])
  x_val, y_val = feats[n - n_val:], labels[n - n_val:]
  head = {k: params["params"][k] for k in HEAD}
  opt = optax.adamw(t.learning_rate, weight_decay=t.weight_decay)
  opt_state = opt.init(head)

  def loss_fn(h, f, lab):
    return optax.softmax_cross_entropy_with_integer_labels(head_logits(h, f), lab).mean()

  @jax.jit
  def step_fn(h, s, f, lab):
    loss, g = jax.value_and_grad(loss_fn)(h, f, lab)
    u, s = opt.update(g, s, h)
    return optax.apply_updates(h, u), s, loss

  accuracy = jax.jit(lambda h: (head_logits(h, x_val).argmax(-1) == y_val).mean())
  best_acc, best_step, best = float(accuracy(head)), 0, head
  rows = [{"step": 0, "val_class_accuracy": best_acc}]
  log(f"class head: validation accuracy {best_acc:.4f} before ({n_val} views)")
  rng = np.random.default_rng(t.seed)
  check = t.eval_every or t.steps
  for step in range(1, t.steps + 1):
    i = rng.choice(len(x), min(t.batch_size, len(x)), replace=False)
    head, opt_state, loss = step_fn(head, opt_state, x[i], y[i])
    if step % check == 0 or step == t.steps:
      acc = float(accuracy(head))
      rows.append({"step": step, "loss": float(loss), "class_ce": float(loss),
                   "val_class_accuracy": acc})
      if acc > best_acc:
        best_acc, best_step, best = acc, step, head
  log(f"class head: kept step {best_step}, validation accuracy {best_acc:.4f}")
  return {"params": {**params["params"], **best}}, rows, best_step
