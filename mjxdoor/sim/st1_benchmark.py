"""ST1 handle detection on rendered scenes: ``python -m mjxdoor.sim.st1_benchmark``.

For each handle type, distance (1.0–2.5 m from the camera) and base pose, the wrist camera's
depth (with RGB-D noise σ = 0.0015·z²) and the renderer's handle mask give a pose estimate;
it is compared with the same estimate from noise-free depth (the sensing error), with the
handle's grasp point (the offset an ST2 grasp must add per type) and with the door normal.
"""
from __future__ import annotations

import numpy as np

from mjxdoor import scene
from mjxdoor.onboard import handle_detection as hd
from mjxdoor.sim.robot import SimRobot

CAMERA_AHEAD = 0.58  # the wrist camera sits this far ahead of the base origin at home


def run(handles=("lever", "knob", "bar"), distances=(1.0, 1.75, 2.5),
        poses=((0.0, 0.0), (-0.2, 0.15), (0.15, -0.15)), seed: int = 0) -> list[dict]:
  rng = np.random.default_rng(seed)
  rows = []
  for handle in handles:
    for dist in distances:
      for dy, yaw in poses:
        cfg = scene.SceneConfig(width=1.0, handle=handle,
                                base_pose=(-dist - CAMERA_AHEAD, dy - 0.2, yaw))
        robot = SimRobot(cfg)
        _, depth, mask, k, base_from_cam = robot.handle_view()
        row = {"handle": handle, "distance": dist, "dy": dy, "yaw": yaw, "pixels": int(mask.sum())}
        try:
          clean = hd.estimate(depth, mask, k, base_from_cam, rng=np.random.default_rng(1))
          noisy = hd.estimate(hd.depth_noise(depth, rng), mask, k, base_from_cam,
                              rng=np.random.default_rng(1))
        except hd.NoHandle as e:
          rows.append({**row, "error": str(e)})
          continue
        m, d = robot.m, robot.d
        base = m.body("base").id
        rb = d.xmat[base].reshape(3, 3)
        grasp = rb.T @ (d.site_xpos[m.site("grasp_target").id] - d.xpos[base])
        door_normal = rb.T @ np.array([-1.0, 0.0, 0.0])
        rows.append({**row,
                     "sensing_error_m": float(np.linalg.norm(noisy.position - clean.position)),
                     "grasp_offset_m": float(np.linalg.norm(clean.position - grasp)),
                     "normal_error_deg": float(np.degrees(np.arccos(np.clip(noisy.normal @ door_normal, -1, 1)))),
                     "vertical_error_deg": float(np.degrees(np.arccos(np.clip(noisy.vertical[2], -1, 1))))})
  return rows


def main() -> int:
  rows = run()
  print("| handle | distance (m) | max position error (m) | max normal error (°) | max vertical error (°) | centroid→grasp point (m) |")
  print("|---|---|---|---|---|---|")
  for handle in ("lever", "knob", "bar"):
    for dist in (1.0, 1.75, 2.5):
      sel = [r for r in rows if r["handle"] == handle and r["distance"] == dist and "error" not in r]
      if not sel:
        print(f"| {handle} | {dist} | no handle | | | |")
        continue
      print(f"| {handle} | {dist} | {max(r['sensing_error_m'] for r in sel):.4f} | "
            f"{max(r['normal_error_deg'] for r in sel):.1f} | {max(r['vertical_error_deg'] for r in sel):.1f} | "
            f"{np.mean([r['grasp_offset_m'] for r in sel]):.3f} |")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
