"""What APF's ST1–ST3 hand over to ST4, recorded as training starts for an RL ST4:
``python -m mjxdoor.sim.handover --out artifacts/handover_postures.npz``.

An RL policy run as ST4 takes over the arm where ST2 grasped and ST3 explored: a posture the
arm reached by velocity IK along its approach, which is far from the single grasp posture a
training episode starts in (joint 1 near 0 rad rather than ±0.63, the hand 0.6–0.87 m ahead
of the base rather than 0.69 m). Each run here is the full-sequence scene
(``full_scene.make_robot``) driven by ``run_task(..., stop_before="ST4")``; what it keeps
per door is the arm's joint angles and the door's angle at the hand-over. ``DoorEnvConfig.
doors.start_postures`` names such a file: every episode then starts in a recorded posture of its
own opening and handle type (``envs.door_env``), the hand welded where it holds the handle.

The file's format lives with the onboard spec: ``mjxdoor.onboard.postures``.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from mjxdoor.onboard.postures import ARRAYS, HANDLES, OPENINGS, write

WIDTHS = (0.75, 0.9, 1.0, 1.25, 1.5)


def record_one(cell) -> dict | None:
  """One door (opening, handle, width, seed): the arm and door at ST4's start, or None when
  the sequence did not get there (a failed or stopped ST1–ST3)."""
  os.environ.setdefault("MUJOCO_GL", "egl")
  from mjxdoor.onboard import segmentation as seg
  from mjxdoor.onboard.apf import readings as rd
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.onboard.apf.task import run_task
  from mjxdoor.sim import full_scene
  opening, handle, width, seed, masks = cell
  cfg = APFConfig()
  robot = seg.with_masks(full_scene.make_robot(opening, handle, width, seed,
                                               control_dt=cfg.control_dt), masks)
  try:
    task = run_task(robot, cfg, seed=seed, stop_before="ST4")
    if task.state != "PAUSED":
      return None
    r = rd.Readings.from_robot(robot)
    return {"q": np.asarray(r.q, float), "opening": OPENINGS.index(opening),
            "handle": HANDLES.index(handle), "width": width, "seed": seed,
            "door_angle": float(robot.door_angle())}
  finally:
    robot.close()


def record(widths=WIDTHS, seeds: int = 3, workers: int = 2, masks: str = "renderer",
           progress: bool = True) -> tuple[dict, int]:
  """Every opening × handle × width × seed; returns (arrays, doors that failed before ST4)."""
  cells = [(o, h, w, s, masks) for o in OPENINGS for h in HANDLES for w in widths
           for s in range(seeds)]
  rows, start = [], time.perf_counter()
  with ProcessPoolExecutor(max_workers=workers) as pool:
    for i, row in enumerate(pool.map(record_one, cells), 1):
      rows.append(row)
      if progress:
        rate = i / (time.perf_counter() - start)
        print(f"\rhand-overs {i}/{len(cells)}  {rate:.2f} doors/s  ETA {(len(cells) - i) / rate:4.0f} s",
              end="", flush=True)
  if progress:
    print()
  kept = [r for r in rows if r is not None]
  if not kept:
    raise RuntimeError("no door reached ST4: nothing to record")
  arrays = {k: np.asarray([r[k] for r in kept]) for k in ARRAYS}
  return arrays, len(rows) - len(kept)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--out", default="artifacts/handover_postures.npz")
  from mjxdoor.sim.apf_cli import door_width
  p.add_argument("--widths", type=door_width, nargs="+", default=list(WIDTHS))
  p.add_argument("--seeds", type=int, default=3)
  p.add_argument("--workers", type=int, default=2)
  p.add_argument("--masks", default="renderer", help="ST1's masks: renderer, learned or bbox")
  args = p.parse_args(argv)
  start = time.perf_counter()
  arrays, failed = record(args.widths, args.seeds, args.workers, args.masks)
  path = write(args.out, arrays, {"widths": args.widths, "seeds": args.seeds, "masks": args.masks,
                                  "doors_before_st4_failed": failed,
                                  "wall_s": round(time.perf_counter() - start, 1)})
  q = arrays["q"]
  print(f"wrote {path}: {len(q)} hand-overs ({failed} doors failed before ST4); joint ranges "
        + json.dumps({f"q{i + 1}": [round(float(q[:, i].min()), 2), round(float(q[:, i].max()), 2)]
                      for i in range(7)}))
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
