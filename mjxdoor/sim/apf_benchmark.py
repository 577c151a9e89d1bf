"""The APF pipeline's measured targets: ``python -m mjxdoor.sim.apf_benchmark``.

* full-sequence success (ST1 → drive through the doorway, no collision) over opening types ×
  handle types × widths × seeds, with ST3's opening type checked in every run that got there
  (``--policy P``: an exported RL policy runs ST4 instead of the APF opener);
* one controller period (hand state by forward kinematics, APF, IK) timed on this CPU, on the
  readings of a real ST4 run.

Writes a JSON record (``--json``) and prints markdown tables.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import re
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from mjxdoor import provenance

OPENINGS = ("push_cw", "push_ccw", "pull_cw", "pull_ccw")
HANDLES = ("lever", "knob", "bar")
WIDTHS = (0.75, 0.9, 1.25)


def _one(cell) -> dict:
  os.environ.setdefault("MUJOCO_GL", "egl")
  from mjxdoor.onboard import Policy
  from mjxdoor.sim.apf_full import run_full
  from mjxdoor.onboard.apf.config import APFConfig
  opening, handle, width, seed, masks, policy, changes = cell
  try:
    r = run_full(opening, handle, width, seed, masks=masks, cfg=APFConfig().with_changes(changes),
                 policy=Policy.load(policy) if policy else None)
  except Exception as e:  # one door's error is that door's failure, not the grid's end
    return dict(opening=opening, handle=handle, width=width, seed=seed, masks=masks,
                st4=f"rl:{policy}" if policy else "apf", success=False, state="ERROR",
                reason=f"error: {type(e).__name__}: {e}", collided=False, st3_opening=None,
                st3_correct=None, subtasks={})
  t = r.task
  return dict(opening=opening, handle=handle, width=width, seed=seed, masks=r.masks,
              st4=f"rl:{policy}" if policy else "apf",
              success=bool(r.success),
              state=t.state, reason=t.reason, collided=bool(r.collided),
              st3_opening=t.opening, st3_correct=(t.opening == opening) if t.opening else None,
              subtasks={rec.name: [rec.outcome, round(rec.duration_s, 2)] for rec in t.records},
              grasp_error_m=r.grasp_error(), max_clear_width=r.max_clear_width,
              wall_s=r.wall_s, **r.metrics)


def run_grid(openings=OPENINGS, handles=HANDLES, widths=WIDTHS, seeds=3, workers: int = 2,
             progress: bool = True, masks: str | None = None, policy=None,
             apf_changes: dict | None = None) -> list[dict]:
  """Every door of the grid; ST1's masks from ``masks`` (``run_full``; default the shipped
  segmentation network); ST4 by the exported policy file ``policy`` if given, else APF;
  ``apf_changes``: ``APFConfig`` knobs to change from their defaults, by dotted name
  (``{"guard.rl_guard_force": 0.0}``)."""
  policy = str(policy) if policy else None
  changes = dict(apf_changes or {})
  cells = [(o, h, w, s, masks, policy, changes) for o in openings for h in handles
           for w in widths for s in range(seeds)]
  rows = []
  bar = _progress(len(cells), progress)
  with ProcessPoolExecutor(max_workers=workers) as pool:
    # As they finish, not in order: a slow run must not hold the progress bar.
    for future in as_completed([pool.submit(_one, c) for c in cells]):
      rows.append(future.result())
      bar.update(1)
      bar.set_postfix(success=f"{np.mean([r['success'] for r in rows]):.2f}")
  bar.close()
  order = {c[:4]: i for i, c in enumerate(cells)}
  return sorted(rows, key=lambda r: order[(r["opening"], r["handle"], r["width"], r["seed"])])


_BOOLS = {"true": True, "1": True, "on": True, "false": False, "0": False, "off": False}
"""The spellings an ``--apf-set`` switch may take."""


def apf_changes(items) -> dict:
  """``["GROUP.KNOB=VALUE", ...]`` (``"st1.detection_retries=5"``) as APFConfig changes by
  dotted name, each value parsed as its knob's type, checked by building the config."""
  from mjxdoor.onboard.apf.config import APFConfig
  types = APFConfig.knob_types()
  changes = {}
  for item in items:
    name, sep, value = item.partition("=")
    if not sep:
      raise SystemExit(f"--apf-set {item!r}: expected GROUP.KNOB=VALUE "
                       f"(e.g. guard.rl_guard_force=0)")
    if name not in types:  # the config's error names what there is
      try:
        APFConfig().with_changes({name: None})
      except ValueError as e:
        raise SystemExit(f"--apf-set {item!r}: {e}") from None
      raise SystemExit(f"--apf-set {item!r}: not a knob")
    kind = types[name]
    try:
      if kind == "bool":
        changes[name] = _BOOLS[value.strip().lower()]
      else:
        changes[name] = int(value) if kind == "int" else float(value)
    except (KeyError, ValueError):
      what = {"bool": "true or false", "int": "an integer"}.get(kind, "a number")
      raise SystemExit(f"--apf-set {item!r}: {value!r} is not {what}") from None
  try:
    APFConfig().with_changes(changes)
  except ValueError as e:
    raise SystemExit(f"--apf-set: {e}") from None
  return changes


def _progress(total: int, enabled: bool):
  from tqdm import tqdm
  return tqdm(total=total, disable=not enabled, unit="run", desc="full sequence")


def timing(calls: int = 2000) -> dict:
  """Per-period cost (ms) of the onboard ST4 controller on recorded readings."""
  from mjxdoor.door_types import OpeningType
  from mjxdoor.onboard.apf import readings as rd
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.onboard.apf.opener import DoorOpener
  from mjxdoor.sim.robot import SimRobot
  cfg = APFConfig()
  kind = OpeningType.PUSH_CCW
  robot = SimRobot.st4(1.0, 0.0, kind)
  opener = DoorOpener(cfg, kind.psi_x, kind.psi_y)
  opener.begin(rd.Readings.from_robot(robot))
  recorded = []
  for _ in range(60):
    r = rd.Readings.from_robot(robot)
    recorded.append(r)
    cmd = opener(r)
    robot.command(cmd.joint_velocity, cmd.v, cmd.omega)
    robot.step()
  wall, cpu = np.empty(calls), np.empty(calls)
  for i in range(calls):
    r = recorded[i % len(recorded)]
    t0, c0 = time.perf_counter(), time.thread_time()
    opener(r)
    wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
  # Wall time includes whatever else the CPU runs; the thread's CPU time is the step's own cost.
  ms, cms = wall * 1e3, cpu * 1e3
  return dict(calls=calls, p50_ms=float(np.percentile(ms, 50)), p99_ms=float(np.percentile(ms, 99)),
              max_ms=float(ms.max()), cpu_p50_ms=float(np.percentile(cms, 50)),
              cpu_p99_ms=float(np.percentile(cms, 99)), load_avg=os.getloadavg()[0])


def summary(rows: list[dict]) -> str:
  out = []
  ok = [r["success"] for r in rows]
  out.append(f"full-sequence success {np.mean(ok):.3f} ({sum(ok)}/{len(ok)})")
  st3 = [r["st3_correct"] for r in rows if r["st3_correct"] is not None]
  out.append(f"ST3 opening type correct in {sum(st3)}/{len(st3)} runs that finished ST3")
  out.append("")
  out.append("| opening | handle | " + " | ".join(f"{w} m" for w in sorted({r['width'] for r in rows})) + " |")
  out.append("|---|---|" + "---|" * len({r["width"] for r in rows}))
  cells = collections.defaultdict(list)
  for r in rows:
    cells[(r["opening"], r["handle"], r["width"])].append(r["success"])
  for o in dict.fromkeys(r["opening"] for r in rows):
    for h in dict.fromkeys(r["handle"] for r in rows):
      vals = [f"{sum(cells[(o, h, w)])}/{len(cells[(o, h, w)])}" for w in sorted({r['width'] for r in rows})]
      out.append(f"| {o} | {h} | " + " | ".join(vals) + " |")
  reasons = collections.Counter(_failure(r) for r in rows if not r["success"])
  if reasons:
    out.append("")
    out.append("failures: " + "; ".join(f"{n}× {k}" for k, n in reasons.most_common()))
  good = [r for r in rows if r["success"]]
  if good:
    out.append("")
    out.append("successful runs, mean: " + ", ".join(
        f"{k} {np.mean([r[k] for r in good]):.3f}" for k in
        ("peak_force", "mean_force", "peak_torque", "mean_torque", "mean_joint_effort",
         "mean_joint_acc", "mean_joint7_acc")))
  return "\n".join(out)


def _failure(row: dict) -> str:
  """A failure's kind: its reason with the numbers taken out, so alike failures group."""
  if not row["reason"]:
    return "collision" if row["collided"] else "unknown"
  kind = re.sub(r"(?<![A-Za-z])-?\d+(\.\d+)?", "#", row["reason"])
  return kind + (" (with a collision)" if row["collided"] else "")


def _cpu() -> str:
  try:
    with open("/proc/cpuinfo", encoding="utf-8") as f:
      for line in f:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor()


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--seeds", type=int, default=3, help="start poses per cell")
  from mjxdoor.sim.apf_cli import door_width
  p.add_argument("--widths", type=door_width, nargs="+", default=list(WIDTHS))
  p.add_argument("--openings", nargs="+", default=list(OPENINGS), choices=OPENINGS)
  p.add_argument("--handles", nargs="+", default=list(HANDLES), choices=HANDLES)
  p.add_argument("--workers", type=int, default=2)
  p.add_argument("--json", help="write every run's record here")
  p.add_argument("--timing-only", action="store_true")
  p.add_argument("--quiet", action="store_true")
  p.add_argument("--masks", choices=["learned", "renderer", "bbox"],
                 help="ST1's handle mask (default: the shipped segmentation network)")
  p.add_argument("--policy", help="an exported policy (.npz) that runs ST4 instead of APF")
  p.add_argument("--apf-set", action="append", default=[], metavar="GROUP.KNOB=VALUE",
                 help="change an APFConfig knob, e.g. guard.rl_guard_force=0 (repeatable)")
  a = p.parse_args(argv)
  changes = apf_changes(a.apf_set)  # a bad name or value is refused before any run starts
  if a.policy:
    from mjxdoor.onboard import Policy
    Policy.load(a.policy)  # a bad file is refused here, by name, before any run starts
  t = timing()
  print(f"controller period (FK + APF + IK), {t['calls']} calls: wall p50 {t['p50_ms']:.3f} ms, "
        f"p99 {t['p99_ms']:.3f} ms, max {t['max_ms']:.3f} ms; thread CPU time p50 "
        f"{t['cpu_p50_ms']:.3f} ms, p99 {t['cpu_p99_ms']:.3f} ms (load average {t['load_avg']:.1f})")
  record = dict(cpu=_cpu(), timing=t, apf_changes=changes,
                commit=provenance.commit())
  if not a.timing_only:
    start = time.perf_counter()
    rows = run_grid(a.openings, a.handles, a.widths, a.seeds, a.workers, not a.quiet, a.masks,
                    a.policy, changes)
    record.update(rows=rows, wall_s=time.perf_counter() - start)
    print(summary(rows))
  if a.json:
    with open(a.json, "w", encoding="utf-8") as f:
      json.dump(record, f, indent=1)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
