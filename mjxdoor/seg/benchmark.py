"""The learned segmentation measured: ``python -m mjxdoor.seg.benchmark [--model FILE]``.

1. Held-out split (``dataset.HELDOUT``: hues and a distance band training never saw), the
   numpy network: mask IoU per view (and pooled over pixels) by distance band, class
   accuracy (``none`` included) and the confusion matrix.
2. ST1 on the held-out views: the handle position from the learned mask, from its filled
   bounding box and from the renderer's box, each against the renderer's mask on the same
   (noisy) depth — the error the mask adds.
3. ST1 on rendered scenes of the full-sequence look (``SimRobot.handle_view``), as
   ``mjxdoor.sim.st1_benchmark``: noisy depth with the learned / bbox / renderer mask,
   against the renderer's mask on noise-free depth.
4. Inference time of ``HandleSegmenter.predict`` per 320×240 frame on this CPU.
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from mjxdoor.onboard import handle_detection as hd
from mjxdoor.onboard import segmentation as seg

DEFAULT_MODEL = "artifacts/handle_seg.npz"
BANDS = ((0.5, 1.0), (1.0, 1.6), (1.6, 1.9), (1.9, 2.5))


def _iou(a, b) -> float:
  union = (a | b).sum()
  return float((a & b).sum() / union) if union else float("nan")


def predict_all(segmenter: seg.HandleSegmenter, data: dict) -> list[seg.Segmentation]:
  return [segmenter.predict(r, d) for r, d in zip(data["rgb"], data["depth"])]


def heldout_metrics(preds, data: dict) -> dict:
  label = data["label"].astype(int)
  pred_cls = np.array([seg.CLASSES.index(p.handle_class) for p in preds])
  confusion = np.zeros((len(seg.CLASSES),) * 2, int)
  np.add.at(confusion, (label, pred_cls), 1)
  has = label > 0
  ious = np.array([_iou(p.mask, m) if h else np.nan for p, m, h in zip(preds, data["mask"], has)])
  bands = []
  for lo, hi in BANDS:
    sel = has & (data["distance"] >= lo) & (data["distance"] < hi)
    inter = sum(int((preds[i].mask & data["mask"][i]).sum()) for i in np.nonzero(sel)[0])
    union = sum(int((preds[i].mask | data["mask"][i]).sum()) for i in np.nonzero(sel)[0])
    bands.append({"band_m": [lo, hi], "views": int(sel.sum()),
                  "iou_mean": float(np.nanmean(ious[sel])) if sel.any() else None,
                  "iou_pooled": inter / union if union else None,
                  "class_accuracy": float((pred_cls[sel] == label[sel]).mean()) if sel.any() else None})
  inter = sum(int((p.mask & m).sum()) for p, m in zip(preds, data["mask"]))
  union = sum(int((p.mask | m).sum()) for p, m, h in zip(preds, data["mask"], has) if h)
  return {"views": len(label), "with_handle": int(has.sum()),
          "iou_mean": float(np.nanmean(ious)), "iou_median": float(np.nanmedian(ious)),
          "iou_pooled": inter / union, "class_accuracy": float((pred_cls == label).mean()),
          "false_handle": int(((label == 0) & (pred_cls > 0)).sum()),
          "missed_handle": int(((label > 0) & (pred_cls == 0)).sum()),
          "confusion": confusion.tolist(), "bands": bands}


def st1_on_heldout(preds, data: dict, seed: int = 0) -> dict:
  """Camera-frame position error (m) of each mask source against the renderer's mask on the
  same depth, views at 1.0–2.5 m with a handle."""
  k = hd.Intrinsics.from_fovy(58.0, seg.IMAGE_SHAPE[1], seg.IMAGE_SHAPE[0])
  eye = np.eye(4)
  errors = {"learned": [], "bbox": [], "bbox_renderer": []}
  no_pose = {s: 0 for s in errors}
  reference_failed = 0
  for p, depth, mask, dist, lab in zip(preds, data["depth"], data["mask"], data["distance"],
                                       data["label"]):
    if lab == 0 or not 1.0 <= dist <= 2.5:
      continue
    try:
      ref = hd.estimate(depth, mask, k, eye, rng=np.random.default_rng(seed)).position
    except hd.NoHandle:
      reference_failed += 1
      continue
    for source, m in (("learned", p.mask), ("bbox", seg.bbox_mask(p.mask)),
                      ("bbox_renderer", seg.bbox_mask(mask))):
      try:
        est = hd.estimate(depth, m, k, eye, rng=np.random.default_rng(seed)).position
        errors[source].append(float(np.linalg.norm(est - ref)))
      except hd.NoHandle:
        no_pose[source] += 1
  return {s: _stats(e) | {"no_pose": no_pose[s]} for s, e in errors.items()} | {
      "reference_no_pose": reference_failed}


def _stats(e) -> dict:
  e = np.asarray(e)
  if not len(e):
    return {"n": 0}
  return {"n": int(len(e)), "mean_m": float(e.mean()), "median_m": float(np.median(e)),
          "p95_m": float(np.percentile(e, 95)), "max_m": float(e.max()),
          "within_2cm": float((e <= 0.02).mean())}


def st1_on_scenes(segmenter, handles=("lever", "knob", "bar"), distances=(1.0, 1.5, 2.0, 2.5),
                  poses=((0.0, 0.0), (-0.2, 0.15), (0.15, -0.15)), seed: int = 0) -> list[dict]:
  """Base-frame position error of each mask source on noisy depth, against the renderer's
  mask on noise-free depth (the st1_benchmark's scenes)."""
  from mjxdoor import scene
  from mjxdoor.sim.robot import SimRobot
  from mjxdoor.sim.st1_benchmark import CAMERA_AHEAD
  rng = np.random.default_rng(seed)
  rows = []
  for handle in handles:
    for dist in distances:
      for dy, yaw in poses:
        robot = SimRobot(scene.SceneConfig(width=1.0, handle=handle,
                                           base_pose=(-dist - CAMERA_AHEAD, dy - 0.2, yaw)))
        rgb, depth, mask, k, pose = robot.handle_view()
        robot.close()
        noisy = hd.depth_noise(depth, rng)
        s = segmenter.predict(rgb, noisy)
        row = {"handle": handle, "distance": dist, "dy": dy, "yaw": yaw,
               "class": s.handle_class, "iou": _iou(s.mask, mask)}
        ref = hd.estimate(depth, mask, k, pose, rng=np.random.default_rng(1)).position
        for source, m in (("renderer", mask), ("learned", s.mask), ("bbox", seg.bbox_mask(s.mask))):
          try:
            est = hd.estimate(noisy, m, k, pose, rng=np.random.default_rng(1)).position
            row[f"{source}_error_m"] = float(np.linalg.norm(est - ref))
          except hd.NoHandle:
            row[f"{source}_error_m"] = None
        rows.append(row)
  return rows


def timing(segmenter, data: dict, frames: int = 40, repeats: int = 3) -> dict:
  """Wall time of ``predict`` per frame (ms): the best of ``repeats`` passes' medians."""
  n = min(frames, len(data["rgb"]))
  medians, all_t = [], []
  for _ in range(repeats):
    t = []
    for i in range(n):
      start = time.perf_counter()
      segmenter.predict(data["rgb"][i], data["depth"][i])
      t.append(1000 * (time.perf_counter() - start))
    medians.append(float(np.median(t)))
    all_t += t
  return {"frames": n, "repeats": repeats, "median_ms": min(medians),
          "p90_ms": float(np.percentile(all_t, 90)), "cpu": _cpu(), "numpy": np.__version__,
          "python": platform.python_version()}


def timing_against(models: dict, data: dict, frames: int = 40, rounds: int = 5) -> dict:
  """``timing`` of several files ({name: HandleSegmenter}) taken in turns, one pass each per
  round, so a change in the machine's load falls on all of them alike: each one's median,
  and every one's ratio to the first."""
  results = {name: [] for name in models}
  for _ in range(rounds):
    for name, segmenter in models.items():
      results[name].append(timing(segmenter, data, frames, repeats=1)["median_ms"])
  first = min(next(iter(results.values())))
  return {"frames": min(frames, len(data["rgb"])), "rounds": rounds, "cpu": _cpu(),
          "models": {name: {"median_ms": min(t), "ratio_to_first": min(t) / first}
                     for name, t in results.items()}}


APF_DOORS = (("push_ccw", "lever", 0.9, 0), ("push_cw", "knob", 1.0, 1), ("pull_ccw", "bar", 0.9, 2),
             ("pull_cw", "lever", 1.25, 3), ("push_ccw", "knob", 0.75, 4), ("push_cw", "bar", 1.25, 5))
"""(opening, handle, width, seed) of the small full-sequence comparison: every opening and
handle type."""


def apf_grid(seeds: int = 1) -> tuple:
  """Every opening × handle type × width of ``mjxdoor.sim.apf_benchmark``, ``seeds`` seeds each."""
  from mjxdoor.sim.apf_benchmark import HANDLES, OPENINGS, WIDTHS
  return tuple((o, h, w, s) for o in OPENINGS for h in HANDLES for w in WIDTHS for s in range(seeds))


def apf_compare(model_path, doors=APF_DOORS, sources=("renderer", "learned"), workers: int = 1) -> list[dict]:
  """The full APF task (``mjxdoor.sim.apf_full.run_full``) on the same doors with each mask
  source."""
  cells = [(d, s, str(model_path)) for d in doors for s in sources]
  if workers > 1:
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(workers) as ex:
      return list(ex.map(_apf_one, cells))
  return [_apf_one(c) for c in cells]


def _apf_one(cell) -> dict:
  import os
  os.environ.setdefault("MUJOCO_GL", "egl")
  from mjxdoor.sim import apf_full
  (opening, handle, width, seed), source, model = cell
  r = apf_full.run_full(opening, handle, width, seed, masks=source, segmentation_model=model)
  return {"opening": opening, "handle": handle, "width": width, "seed": seed, "masks": source,
          "success": bool(r.success), "state": r.task.state, "reason": r.task.reason,
          "handle_class": r.task.handle_class, "grasp_error_m": r.grasp_error(),
          "wall_s": round(r.wall_s, 1)}


def _cpu() -> str:
  try:
    with open("/proc/cpuinfo", encoding="utf-8") as f:
      names = [l.split(":", 1)[1].strip() for l in f if l.startswith("model name")]
    return f"{names[0]} ({len(names)} cores)"
  except (OSError, IndexError):
    return platform.processor()


def main(argv=None) -> int:
  from mjxdoor.seg import dataset
  ap = argparse.ArgumentParser(prog="python -m mjxdoor.seg.benchmark", description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--model", default=DEFAULT_MODEL)
  ap.add_argument("--heldout-images", type=int, default=480)
  ap.add_argument("--seed", type=int, default=0, help="the data seed of the training run")
  ap.add_argument("--cache-dir", default="runs/seg_cache")
  ap.add_argument("--no-scenes", action="store_true", help="skip the rendered ST1 scenes")
  ap.add_argument("--apf", action="store_true",
                  help="also run the full APF task on APF_DOORS with renderer and learned masks")
  ap.add_argument("--apf-doors", type=int, default=len(APF_DOORS), help="the first N of APF_DOORS")
  ap.add_argument("--apf-grid", type=int, metavar="SEEDS",
                  help="instead of APF_DOORS, the APF benchmark's grid with SEEDS seeds per door")
  ap.add_argument("--apf-only", action="store_true", help="only the APF comparison")
  ap.add_argument("--workers", type=int, default=1, help="processes for --apf")
  ap.add_argument("--timing-against", nargs="+", metavar="MODEL",
                  help="only the inference time: --model and these files, measured in turns")
  ap.add_argument("--json", help="write every number here")
  args = ap.parse_args(argv)
  segmenter = seg.HandleSegmenter.load(args.model)
  if args.timing_against:
    from mjxdoor.seg import dataset
    data = dataset.load_split(dataset.HELDOUT, args.heldout_images,
                              args.seed + dataset.HELDOUT_SEED_OFFSET, args.cache_dir,
                              workers=args.workers)
    models = {args.model: segmenter,
              **{m: seg.HandleSegmenter.load(m) for m in args.timing_against}}
    out = {"timing_against": timing_against(models, data)}
    for name, t in out["timing_against"]["models"].items():
      print(f"{name}: median {t['median_ms']:.1f} ms per frame, {t['ratio_to_first']:.2f}× the first")
    if args.json:
      with open(args.json, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    return 0
  if args.apf_only:
    doors = apf_grid(args.apf_grid) if args.apf_grid else APF_DOORS[:args.apf_doors]
    out = {"model": args.model, "apf": apf_compare(args.model, doors, workers=args.workers)}
    print(report_apf(out["apf"]))
    if args.json:
      with open(args.json, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    return 0
  data = dataset.load_split(dataset.HELDOUT, args.heldout_images,
                            args.seed + dataset.HELDOUT_SEED_OFFSET, args.cache_dir,
                            workers=args.workers)
  preds = predict_all(segmenter, data)
  out = {"model": args.model, "heldout": heldout_metrics(preds, data),
         "st1_heldout": st1_on_heldout(preds, data), "timing": timing(segmenter, data)}
  if not args.no_scenes:
    out["st1_scenes"] = st1_on_scenes(segmenter)
  if args.apf:
    out["apf"] = apf_compare(args.model, APF_DOORS[:args.apf_doors], workers=args.workers)
  print(report(out))
  if args.json:
    with open(args.json, "w", encoding="utf-8") as f:
      json.dump(out, f, indent=1)
  return 0


def report(out: dict) -> str:
  h = out["heldout"]
  lines = [f"held-out: {h['views']} views ({h['with_handle']} with a handle): mask IoU mean "
           f"{h['iou_mean']:.3f}, median {h['iou_median']:.3f}, pooled {h['iou_pooled']:.3f}; "
           f"class accuracy {h['class_accuracy']:.4f} ({h['false_handle']} false handles, "
           f"{h['missed_handle']} missed)",
           "| distance (m) | views | IoU mean | IoU pooled | class accuracy |", "|---|---:|---:|---:|---:|"]
  for b in h["bands"]:
    f = lambda v, p=3: "—" if v is None else f"{v:.{p}f}"
    lines.append(f"| {b['band_m'][0]}–{b['band_m'][1]} | {b['views']} | {f(b['iou_mean'])} | "
                 f"{f(b['iou_pooled'])} | {f(b['class_accuracy'], 4)} |")
  lines += ["", f"confusion (rows true, columns predicted; {list(seg.CLASSES)}): {h['confusion']}", "",
            "ST1 on held-out views at 1.0–2.5 m, position error against the renderer's mask (m):",
            "| mask | n | mean | median | p95 | max | ≤ 2 cm | no pose |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
  for s, e in out["st1_heldout"].items():
    if isinstance(e, dict) and e.get("n"):
      lines.append(f"| {s} | {e['n']} | {e['mean_m']:.4f} | {e['median_m']:.4f} | {e['p95_m']:.4f} | "
                   f"{e['max_m']:.4f} | {100 * e['within_2cm']:.0f}% | {e['no_pose']} |")
  if "st1_scenes" in out:
    lines += ["", "ST1 on rendered scenes (noisy depth), max position error (m) per handle and distance:",
              "| handle | distance (m) | renderer mask | learned mask | bbox of learned mask | classes |",
              "|---|---:|---:|---:|---:|---|"]
    rows = out["st1_scenes"]
    for handle in dict.fromkeys(r["handle"] for r in rows):
      for dist in dict.fromkeys(r["distance"] for r in rows):
        sel = [r for r in rows if r["handle"] == handle and r["distance"] == dist]
        def worst(key):
          v = [r[key] for r in sel]
          return "no pose" if any(x is None for x in v) else f"{max(v):.4f}"
        lines.append(f"| {handle} | {dist} | {worst('renderer_error_m')} | {worst('learned_error_m')} | "
                     f"{worst('bbox_error_m')} | {','.join(r['class'] for r in sel)} |")
  if "apf" in out:
    lines += ["", report_apf(out["apf"])]
  t = out["timing"]
  lines += ["", f"inference: median {t['median_ms']:.1f} ms per 320×240 frame (p90 {t['p90_ms']:.1f} ms), "
            f"{t['cpu']}, numpy {t['numpy']}"]
  return "\n".join(lines)


def report_apf(rows) -> str:
  lines = ["Full APF task, same doors, renderer vs learned masks:",
           "| opening | handle | width (m) | seed | masks | success | state | class | grasp error (m) | reason |",
           "|---|---|---:|---:|---|---|---|---|---:|---|"]
  for r in rows:
    g = "—" if r["grasp_error_m"] is None else f"{r['grasp_error_m']:.3f}"
    lines.append(f"| {r['opening']} | {r['handle']} | {r['width']} | {r['seed']} | {r['masks']} | "
                 f"{'yes' if r['success'] else 'no'} | {r['state']} | {r['handle_class']} | {g} | {r['reason']} |")
  for s in dict.fromkeys(r["masks"] for r in rows):
    sel = [r for r in rows if r["masks"] == s]
    lines.append(f"\n{s} masks: {sum(r['success'] for r in sel)}/{len(sel)} succeeded")
  return "\n".join(lines)

if __name__ == "__main__":
  raise SystemExit(main())
