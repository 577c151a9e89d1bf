"""``mjxdoor apf``: the whole task by the onboard APF pipeline on the simulated robot.

Prints each subtask's outcome and duration, the estimated and the true handle pose, ψx and
ψy, and the interaction metrics; ``--st4 rl`` runs ST4 by an exported policy, the shipped
generalist unless ``--policy P`` names another (ST1–ST3 stay APF, as in the paper's
real-world comparison).
"""
from __future__ import annotations

import argparse
import logging

import numpy as np

from mjxdoor import robot_spec as rs

OPENINGS = ["push_cw", "push_ccw", "pull_cw", "pull_ccw"]
HANDLES = ["lever", "knob", "bar"]


def door_width(value: str) -> float:
  try:
    return rs.check_door_width(float(value))
  except ValueError as e:
    raise argparse.ArgumentTypeError(str(e)) from None


def add_parser(subparsers) -> argparse.ArgumentParser:
  p = subparsers.add_parser("apf", help="the whole task (ST1–ST4) by the APF pipeline, simulated")
  p.add_argument("--door", default="push_ccw", choices=OPENINGS, help="opening type")
  p.add_argument("--handle", default="lever", choices=HANDLES)
  p.add_argument("--width", type=door_width, default=0.9,
                 help="door width (m), %.1f–%.1f" % rs.SUPPORTED_DOOR_WIDTHS)
  p.add_argument("--st4", default="apf", choices=["apf", "rl"], help="ST4 controller")
  p.add_argument("--policy", help="exported policy (.npz) for --st4 rl (default: the shipped "
                                   "generalist, artifacts/door_any.npz)")
  p.add_argument("--video", help="write the run to this .gif (or .mp4 with imageio-ffmpeg)")
  p.add_argument("--seed", type=int, default=0,
                 help="start pose (lateral offset, yaw) and, for real doors, the door")
  p.add_argument("--door-dynamics", default="real", choices=["real", "fixed"],
                 help="real: the door's closer, hinge and mass drawn by --seed from real "
                      "hardware's ranges; fixed: every door alike, no closer")
  p.add_argument("--masks", choices=["learned", "renderer", "bbox"],
                 help="ST1's handle mask: the shipped segmentation network (default), the "
                      "renderer's ground truth, or the network mask's bounding box")
  p.add_argument("--seg-model", help="a segmentation .npz other than the shipped one")
  p.add_argument("--verbose", action="store_true", help="log every subtask entry and exit")
  p.set_defaults(func=run)
  return p


def report(r) -> str:
  """The human-readable account of one ``apf_full.FullResult``."""
  t = r.task
  lines = [f"{r.opening} door, {r.handle} handle, {r.width:.2f} m, seed {r.seed}: "
           f"{'SUCCESS' if r.success else 'FAILURE'} (task {t.state}"
           f"{', collision' if r.collided else ''}{': ' + t.reason if t.reason else ''}); "
           f"ST1 masks: {r.masks}"]
  for rec in t.records:
    lines.append(f"  {rec.name:<5} {rec.outcome:<8} {rec.duration_s:6.1f} s  {rec.note}")
  if t.grasp_door is not None:
    lines.append(f"handle ({t.handle_class}) grasp point, door frame: estimated "
                 f"{np.round(t.grasp_door, 3)} m, true {np.round(r.true_grasp_door, 3)} m "
                 f"(error {r.grasp_error():.3f} m); normal error {r.normal_error_deg():.1f}°")
  if t.opening:
    lines.append(f"psi_x = {t.psi_x:+d}, psi_y = {t.psi_y:+d}: {t.opening} "
                 f"({'correct' if r.opening_correct else 'WRONG, true ' + r.opening})")
  if r.door is not None:
    lines.append(f"door: {r.door.describe(r.width)}")
  lines.append(f"widest clear width {r.max_clear_width:.2f} m (robot 0.66 m); base ends at "
               f"x = {r.final_base_x:.2f} m")
  mt = r.metrics
  lines.append(f"wrist force  peak {mt['peak_force']:.2f} N, mean {mt['mean_force']:.2f} N")
  lines.append(f"wrist torque peak {mt['peak_torque']:.2f} N·m, mean {mt['mean_torque']:.2f} N·m")
  lines.append(f"mean joint effort {mt['mean_joint_effort']:.2f} N·m, mean joint acceleration "
               f"{mt['mean_joint_acc']:.3f} rad/s² (joint 7: {mt['mean_joint7_acc']:.3f})")
  return "\n".join(lines)


def run(args) -> int:
  from mjxdoor.sim.apf_full import run_full
  if args.verbose:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
  policy = None
  if args.st4 == "rl":
    from mjxdoor.onboard import Policy
    from mjxdoor.sim.compare import GENERALIST
    policy = Policy.load(args.policy or GENERALIST)
  from mjxdoor import door_model
  door = door_model.of(args.door_dynamics, args.width, args.seed)
  r = run_full(args.door, args.handle, args.width, args.seed, policy=policy, video=args.video,
               masks=args.masks, segmentation_model=args.seg_model, door=door)
  print(report(r))
  return 0 if r.success else 1
