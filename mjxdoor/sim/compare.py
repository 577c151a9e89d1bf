"""``mjxdoor compare``: the paper's APF-versus-RL comparison, in the whole task.

Every run is the whole task on the simulated robot: ST1–ST3 by APF, ST4 by APF or by the
RL policy, then the pass. The same doors (widths, dynamics drawn by seed) and the same start
poses serve both controllers. What is compared is the **ST4 window** of each run, as in the
paper's real-robot table: success, ST4 time, wrist force and torque (mean, peak), joint
effort, joint acceleration (all joints, joint 7; and between the arm's start and stop), the
door's peak angular speed and how often the wrist guard stepped in. Writes ``compare.json`` (``runs`` and ``aggregates`` per
controller), ``compare.md`` and ``compare.png`` (wrist force and joint acceleration over ST4
on one door, the paper's Fig. 12).
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from mjxdoor import paper_results, provenance

CONTROLLERS = ("apf", "rl")
REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
SHIPPED_POLICIES = {"push_ccw": REPO_ROOT / "artifacts" / "door_push_ccw.npz"}
GENERALIST = REPO_ROOT / "artifacts" / "door_any.npz"
"""The policy for doors without a specialist: the real-door generalist (docs/GENERALIST.md)."""
ST4_METRICS = ("st4_mean_force_n", "st4_peak_force_n", "st4_mean_torque_nm", "st4_peak_torque_nm",
               "st4_mean_joint_effort_nm", "st4_mean_joint_acc", "st4_mean_joint7_acc",
               "st4_moving_joint_acc", "st4_peak_door_speed", "st4_time_s", "guard_interventions",
               "apf_took_over")
"""Per-run numbers of the ST4 window, averaged in ``aggregates`` over the runs that reached ST4
(``apf_took_over``, 1 or 0 per run, so averages to the share of an RL ST4's runs that APF's
opener took over: ``TaskResult.apf_took_over_at``)."""
NOT_RATIOS = ("guard_interventions", "apf_took_over")
PAPER_METRIC = {"st4_mean_force_n": "mean_force", "st4_peak_force_n": "peak_force",
                "st4_mean_torque_nm": "mean_torque", "st4_peak_torque_nm": "peak_torque",
                "st4_mean_joint_effort_nm": "mean_joint_effort",
                "st4_mean_joint_acc": "mean_joint_acc", "st4_mean_joint7_acc": "mean_joint7_acc"}


def default_policy(door: str) -> pathlib.Path:
  return SHIPPED_POLICIES.get(door, GENERALIST)


@dataclasses.dataclass(frozen=True)
class Run:
  """One run to make: a door, a start pose, a controller."""

  controller: str
  door: str
  handle: str
  width: float
  seed: int
  yaw: float | None = None
  """The start yaw (rad); None: the one drawn from ``seed``."""
  policy: str | None = None
  door_dynamics: str = "real"
  guard: bool = False
  masks: str = "renderer"


class _Trace:
  """Per period of a run: time, wrist force and torque, joint effort and velocity, door
  angle and speed."""

  def __init__(self):
    self.rows = []

  def __call__(self, robot, t):
    f, tau = robot.wrist_wrench()
    _, qd, effort = robot.joint_states()
    dof = robot.m.jnt_dofadr[robot.m.joint("door_hinge").id]
    self.rows.append((t, float(np.linalg.norm(f)), float(np.linalg.norm(tau)),
                      float(np.abs(effort).mean()), qd.copy(), robot.door_angle(),
                      float(robot.d.qvel[dof])))


def st4_window(trace: _Trace, records, qd_before=None) -> dict | None:
  """The ST4 numbers of one run from its trace and its subtask records; None without ST4."""
  st4 = next((r for r in records if r.name == "ST4"), None)
  if st4 is None:
    return None
  end = st4.exited_s if st4.exited_s is not None else float("inf")
  idx = [i for i, row in enumerate(trace.rows) if st4.entered_s + 1e-9 < row[0] <= end + 1e-9]
  if not idx:
    return None
  rows = [trace.rows[i] for i in idx]
  dt = rows[1][0] - rows[0][0] if len(rows) > 1 else 0.2
  before = trace.rows[idx[0] - 1][4] if idx[0] > 0 else rows[0][4]
  qd = np.stack([before] + [r[4] for r in rows])
  acc = np.abs(np.diff(qd, axis=0)) / dt
  # Between the first period (the arm starting from rest) and the last (stopping at the open
  # door): how smoothly the arm moves while it opens. A brisk opening pays its start and stop
  # in two periods; a slow one spreads them thin (docs/FINDINGS.md).
  moving = acc[1:-1] if len(acc) > 2 else acc
  force = np.array([r[1] for r in rows])
  torque = np.array([r[2] for r in rows])
  return {"st4_time_s": float(st4.duration_s), "st4_outcome": st4.outcome,
          "st4_mean_force_n": float(force.mean()), "st4_peak_force_n": float(force.max()),
          "st4_mean_torque_nm": float(torque.mean()), "st4_peak_torque_nm": float(torque.max()),
          "st4_mean_joint_effort_nm": float(np.mean([r[3] for r in rows])),
          "st4_mean_joint_acc": float(acc.mean()), "st4_mean_joint7_acc": float(acc[:, 6].mean()),
          "st4_moving_joint_acc": float(moving.mean()),
          "st4_peak_door_speed": float(max(abs(r[6]) for r in rows)),
          "st4_series": {"t": [r[0] - st4.entered_s for r in rows], "force": force.tolist(),
                         "joint_acc": acc.mean(axis=1).tolist()}}


def run_one(run: Run) -> dict:
  """The whole task for ``run``; its record (errors become that run's failure)."""
  os.environ.setdefault("MUJOCO_GL", "egl")
  from mjxdoor import door_model
  from mjxdoor.onboard import Policy
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.sim.apf_full import run_full
  door = door_model.of(run.door_dynamics, run.width, run.seed)
  record = dataclasses.asdict(run) | {
      "door_model": dataclasses.asdict(door),
      "door_force_at_handle_n": door.handle_force(run.width)}
  trace = _Trace()
  try:
    policy = Policy.load(run.policy) if run.controller == "rl" else None
    # The guard off, unless asked for or the policy was trained behind it: the policy's own
    # commands reach the robot, as the paper ran it.
    guard_on = run.guard or bool(policy is not None and policy.contract.wrist_guard)
    cfg = APFConfig() if guard_on else APFConfig().with_changes({"guard.rl_guard_force": 0.0})
    r = run_full(run.door, run.handle, run.width, run.seed, cfg=cfg, policy=policy,
                 masks=run.masks, door=door, yaw=run.yaw, on_step=trace)
  except Exception as e:  # one door's error is that door's failure, not the comparison's end
    return record | {"success": False, "state": "ERROR", "reason": f"{type(e).__name__}: {e}",
                     "st4": None}
  st4 = st4_window(trace, r.task.records)
  if st4 is not None:
    st4["guard_interventions"] = r.task.guard_interventions
    st4["apf_took_over"] = float(r.task.apf_took_over_at is not None)
    st4["apf_took_over_at"] = r.task.apf_took_over_at
  return record | {"success": bool(r.success), "state": r.task.state, "reason": r.task.reason,
                   "collided": bool(r.collided), "max_clear_width": r.max_clear_width,
                   "st4_success": bool(st4 is not None and st4["st4_outcome"] == "done"),
                   "start_yaw": run.yaw if run.yaw is not None else _start_yaw(run.seed),
                   "wall_s": r.wall_s, "st4": st4}


def _start_yaw(seed: int) -> float:
  from mjxdoor.sim.full_scene import start_pose
  return start_pose(seed)[2]


def plan(door, handle, widths, seeds: int, policy=None, yaws=None,
         door_dynamics: str = "real", guard: bool = False, masks: str = "renderer",
         controllers=CONTROLLERS) -> list[Run]:
  """The ``controllers`` (both by default) on every opening type × handle × width × start
  (seeds, or the ``yaws`` × seeds of ``--grid``). ``door`` and ``handle``: one name or
  several; each door type's RL runs use ``policy`` or, without one, its default policy."""
  unknown = set(controllers) - set(CONTROLLERS)
  if unknown or not controllers:
    raise ValueError(f"controllers must be some of {CONTROLLERS}, got {list(controllers)}")
  doors = [door] if isinstance(door, str) else list(door)
  handles = [handle] if isinstance(handle, str) else list(handle)
  starts = [(s, None) for s in range(seeds)] if yaws is None else [
      (s, y) for y in yaws for s in range(seeds)]
  runs = []
  for d in doors:
    rl_policy = str(policy or default_policy(d))
    runs += [Run(c, d, h, float(w), s, y, rl_policy if c == "rl" else None, door_dynamics,
                 guard, masks)
             for h in handles for w in widths for s, y in starts for c in CONTROLLERS
             if c in controllers]
  return runs


def run_all(runs: list[Run], workers: int = 2, progress: bool = True) -> list[dict]:
  from tqdm import tqdm
  rows = []
  bar = tqdm(total=len(runs), unit="run", desc="compare", disable=not progress)
  if workers <= 1:
    for r in runs:
      rows.append(run_one(r))
      bar.update(1)
  else:
    with ProcessPoolExecutor(max_workers=workers) as pool:
      for future in as_completed([pool.submit(run_one, r) for r in runs]):
        rows.append(future.result())
        bar.update(1)
  bar.close()
  key = lambda r: (r["door"], r["handle"], r["width"],
                   r["yaw"] if r["yaw"] is not None else -9, r["seed"],
                   CONTROLLERS.index(r["controller"]))
  return sorted(rows, key=key)


def aggregates(rows: list[dict]) -> dict:
  """Per controller: success rates and the ST4 numbers' means over runs that reached ST4;
  with several opening types, the same per type under ``by_door``."""
  out = {}
  for c in CONTROLLERS:
    mine = [r for r in rows if r["controller"] == c]
    if not mine:
      continue
    st4 = [r["st4"] for r in mine if r.get("st4")]
    agg = {"runs": len(mine), "success_rate": float(np.mean([r["success"] for r in mine])),
           "st4_success_rate": float(np.mean([r.get("st4_success", False) for r in mine])),
           "reached_st4": len(st4)}
    for m in ST4_METRICS:
      vals = [s[m] for s in st4 if s.get(m) is not None]
      agg[m] = float(np.mean(vals)) if vals else None
    agg["st4_max_peak_force_n"] = max((s["st4_peak_force_n"] for s in st4), default=None)
    out[c] = agg
  out["door_force_at_handle_n"] = float(np.mean([r["door_force_at_handle_n"] for r in rows]))
  doors = sorted({r["door"] for r in rows})
  if len(doors) > 1:
    out["by_door"] = {d: aggregates([r for r in rows if r["door"] == d]) for d in doors}
  return out


def ratios(agg: dict) -> dict:
  """APF / RL for each ST4 number both controllers have (the paper's way round); with
  several opening types, the same per type under ``by_door``."""
  a, b = agg.get("apf"), agg.get("rl")
  if not a or not b:
    return {}
  out = {m: a[m] / b[m] for m in ST4_METRICS
         if a.get(m) and b.get(m) and m not in NOT_RATIOS}
  if "by_door" in agg:
    out["by_door"] = {d: ratios(sub) for d, sub in agg["by_door"].items()}
  return out


def markdown(result: dict) -> str:
  agg, rat = result["aggregates"], result["ratios"]
  names = lambda v: v if isinstance(v, str) else ", ".join(v)
  lines = [f"# APF vs RL in the whole task ({names(result['meta']['door'])}, "
           f"{names(result['meta']['handle'])}, {result['meta']['door_dynamics']} doors)", "",
           f"Door force at the handle to open (closer and friction), mean: "
           f"{agg['door_force_at_handle_n']:.1f} N", "",
           "| | APF | RL | APF/RL | paper APF | paper RL | paper APF/RL |", "|---|---|---|---|---|---|---|"]
  fmt = lambda v: "–" if v is None else f"{v:.3g}"
  for m in ("success_rate", "st4_success_rate") + ST4_METRICS:
    apf, rl = agg.get("apf", {}).get(m), agg.get("rl", {}).get(m)
    paper = paper_results.REAL_WORLD.get(PAPER_METRIC.get(m, ""), (None, None))
    pr = paper_results.real_world_ratio(PAPER_METRIC[m]) if m in PAPER_METRIC else None
    lines.append(f"| {m} | {fmt(apf)} | {fmt(rl)} | {fmt(rat.get(m))} | {fmt(paper[0])} | "
                 f"{fmt(paper[1])} | {fmt(pr)} |")
  lines += ["", "The paper's numbers are its real robot on one 0.9 m Push-CCW lever door; ours "
                "are the simulated robot's ST4 windows.", ""]
  if "by_door" in agg:
    lines += ["| opening type | runs | APF success | RL success | APF/RL peak N | "
              "APF/RL mean N | APF/RL joint acc | RL ST4s APF took over |",
              "|---|---|---|---|---|---|---|---|"]
    for d, sub in agg["by_door"].items():
      r = rat.get("by_door", {}).get(d, {})
      lines.append(f"| {d} | {sub.get('rl', sub.get('apf', {})).get('runs', 0)} | "
                   f"{fmt(sub.get('apf', {}).get('success_rate'))} | "
                   f"{fmt(sub.get('rl', {}).get('success_rate'))} | "
                   f"{fmt(r.get('st4_peak_force_n'))} | {fmt(r.get('st4_mean_force_n'))} | "
                   f"{fmt(r.get('st4_mean_joint_acc'))} | "
                   f"{fmt(sub.get('rl', {}).get('apf_took_over'))} |")
    lines.append("")
  lines += [
            "| controller | door | handle | width | yaw | seed | success | ST4 | ST4 s | peak N | "
            "mean N | acc | state |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
  for r in result["runs"]:
    s = r.get("st4") or {}
    yaw = r.get("start_yaw")
    lines.append(f"| {r['controller']} | {r['door']} | {r['handle']} | {r['width']:g} | "
                 f"{fmt(yaw)} | {r['seed']} | "
                 f"{'yes' if r['success'] else 'no'} | {s.get('st4_outcome', '–')} | "
                 f"{fmt(s.get('st4_time_s'))} | {fmt(s.get('st4_peak_force_n'))} | "
                 f"{fmt(s.get('st4_mean_force_n'))} | {fmt(s.get('st4_mean_joint_acc'))} | "
                 f"{r['state']}{': ' + r['reason'] if r.get('reason') else ''}"
                 f"{_takeover(s)} |")
  return "\n".join(lines) + "\n"


def _takeover(st4: dict) -> str:
  """A run row's note on APF taking ST4 over from the policy, if it did."""
  at = st4.get("apf_took_over_at")
  return "" if at is None else f" (APF took ST4 over at {np.degrees(at):.0f}°)"


def plot(rows: list[dict], path) -> bool:
  """Wrist force and joint acceleration over ST4 for both controllers on the first door
  both got through ST4 on (the paper's Fig. 12); False if there is none."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  by_door = {}
  for r in rows:
    if r.get("st4"):
      by_door.setdefault((r["width"], r["yaw"], r["seed"]), {})[r["controller"]] = r
  pair = next((v for v in by_door.values() if len(v) == 2), None)
  if pair is None:
    return False
  fig, (ax_f, ax_a) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
  for c, color in (("apf", "tab:blue"), ("rl", "tab:orange")):
    s = pair[c]["st4"]["st4_series"]
    ax_f.plot(s["t"], s["force"], color=color, label=c.upper())
    ax_a.plot(s["t"], s["joint_acc"], color=color, label=c.upper())
  first = next(iter(pair.values()))
  ax_f.set_title(f"ST4, {first['door']} {first['width']:g} m, seed {first['seed']}")
  ax_f.set_ylabel("wrist force (N)")
  ax_a.set_ylabel("mean |joint acc| (rad/s²)")
  ax_a.set_xlabel("time in ST4 (s)")
  ax_f.legend()
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)
  return True


def compare(runs: list[Run], out_dir=None, workers: int = 2, progress: bool = True,
            command: str | None = None) -> dict:
  start = time.perf_counter()
  rows = run_all(runs, workers, progress)
  agg = aggregates(rows)
  first = runs[0]
  doors = list(dict.fromkeys(r.door for r in runs))
  handles = list(dict.fromkeys(r.handle for r in runs))
  one = lambda v: v[0] if len(v) == 1 else v  # one name as before; several as a list
  result = {"meta": {"door": one(doors), "handle": one(handles),
                     "door_dynamics": first.door_dynamics, "policy": first.policy or next(
                         (r.policy for r in runs if r.policy), None),
                     "guard": first.guard, "commit": provenance.commit(), "command": command,
                     "wall_s": time.perf_counter() - start,
                     "paper_real_world": paper_results.REAL_WORLD,
                     "paper_ratios": paper_results.REAL_WORLD_RATIOS},
            "runs": rows, "aggregates": agg, "ratios": ratios(agg)}
  if out_dir is not None:
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.json").write_text(json.dumps(result, indent=1), encoding="utf-8")
    (out / "compare.md").write_text(markdown(result), encoding="utf-8")
    plot(rows, out / "compare.png")
  return result


def add_parser(subparsers):
  from mjxdoor.sim.apf_cli import HANDLES, OPENINGS, door_width
  p = subparsers.add_parser("compare", help="APF against the RL policy in ST4 of the whole "
                                            "task, on the same doors (compare.json/md/png)")
  p.add_argument("--door", nargs="+", default=["push_ccw"], choices=[*OPENINGS, "all"],
                 help="opening type(s), or all four")
  p.add_argument("--handle", nargs="+", default=["lever"], choices=[*HANDLES, "all"],
                 help="handle type(s), or all three")
  p.add_argument("--width", type=door_width, nargs="+", default=[0.9], metavar="M",
                 help="door widths (m)")
  p.add_argument("--seeds", type=int, default=3, help="start poses (and real doors) per width")
  p.add_argument("--grid", action="store_true",
                 help="the paper's grid: widths %s × start yaws %s (× --seeds)"
                      % (list(paper_results.WIDTHS), list(paper_results.YAWS)))
  p.add_argument("--policy", help="exported policy for the RL ST4 (default: the shipped one "
                                  "for the door type)")
  p.add_argument("--door-dynamics", default="real", choices=["real", "fixed"])
  p.add_argument("--guard", action="store_true", help="run the RL policy behind the wrist guard")
  p.add_argument("--masks", default="renderer", choices=["learned", "renderer", "bbox"],
                 help="ST1's handle mask (default: the renderer's ground truth)")
  p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS,
                 help="run only these (default: both; one alone gives no APF/RL ratios)")
  p.add_argument("--workers", type=int, default=2)
  p.add_argument("--out", default="runs/compare", help="output directory")
  p.add_argument("--quiet", action="store_true")
  p.set_defaults(func=_main)
  return p


def _main(args) -> int:
  if args.seeds < 1:
    raise ValueError(f"--seeds {args.seeds}: need at least 1")
  from mjxdoor.sim.apf_cli import HANDLES, OPENINGS
  doors = list(OPENINGS) if "all" in args.door else list(dict.fromkeys(args.door))
  handles = list(HANDLES) if "all" in args.handle else list(dict.fromkeys(args.handle))
  from mjxdoor.onboard import Policy
  if "rl" in args.controllers:
    for policy in {args.policy} if args.policy else {default_policy(d) for d in doors}:
      Policy.load(policy)  # a bad file is named before any run starts
  widths = paper_results.WIDTHS if args.grid else args.width
  yaws = paper_results.YAWS if args.grid else None
  runs = plan(doors, handles, widths, args.seeds, args.policy, yaws, args.door_dynamics,
              args.guard, args.masks, list(dict.fromkeys(args.controllers)))
  import sys
  result = compare(runs, args.out, args.workers, not args.quiet,
                   command="mjxdoor " + " ".join(sys.argv[1:]))
  print(markdown(result))
  print(f"wrote {args.out}/compare.json, compare.md, compare.png")
  return 0
