"""A benchmark's files: grid.json (the records), grid.md (tables beside the paper's), grid.png.

grid.md uses the paper's layout (rows: initial yaw, columns: door width, cells 'SRate / T',
an average row per width); the paper's numbers (``mjxdoor.paper_results``) stand beside
ours in the RL tables of its grid, and an APF-versus-RL table follows when both ran.
"""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np

from mjxdoor import paper_results as paper

RL = ("rl-mjx", "rl-c")
# (metric, label, unit) of the interaction table; the records name them as EpisodeResult does.
COMPARISON_ROWS = (
    ("success_rate", "success rate", ""),
    ("time_to_open_s", "time to open", "s"),
    ("mean_force", "mean wrist force", "N"),
    ("peak_force", "peak wrist force", "N"),
    ("mean_torque", "mean wrist torque", "N·m"),
    ("peak_torque", "peak wrist torque", "N·m"),
    ("mean_joint_effort", "mean joint effort", "N·m"),
    ("mean_joint_acc", "mean joint acceleration", "rad/s²"),
    ("mean_joint7_acc", "mean joint 7 acceleration", "rad/s²"),
)


def _finite(x) -> bool:
  return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def _clean(obj):
  """NaN/inf -> None, numpy scalars -> Python: strict JSON."""
  if isinstance(obj, dict):
    return {k: _clean(v) for k, v in obj.items()}
  if isinstance(obj, (list, tuple)):
    return [_clean(v) for v in obj]
  if isinstance(obj, (np.floating, float)):
    return float(obj) if math.isfinite(obj) else None
  if isinstance(obj, np.integer):
    return int(obj)
  if isinstance(obj, np.bool_):
    return bool(obj)
  return obj


def groups(result: dict) -> list[tuple[str, str]]:
  seen = []
  for c in result["cells"]:
    key = (c["controller"], c["opening"])
    if key not in seen:
      seen.append(key)
  return seen


def _axes(cells):
  widths = sorted({c["width"] for c in cells})
  yaws = sorted({c["yaw"] for c in cells})
  return widths, yaws


def _st(sr, t) -> str:
  return f"{sr:.2f} / {t:.2f}" if _finite(t) else f"{sr:.2f} / –"


def grid_table(cells: list[dict], with_paper: bool) -> list[str]:
  """One controller × opening: the paper's layout, ours first, the paper's in brackets."""
  widths, yaws = _axes(cells)
  at = {(c["width"], c["yaw"]): c for c in cells}
  head = [f"{w:g} m" for w in widths]
  lines = ["| initial yaw | " + " | ".join(head) + " |", "|---" * (len(widths) + 1) + "|"]
  for y in yaws:
    label = paper.yaw_label(y)
    row = [f"{label} ({y:+.2f})" if label else f"{y:+.2f}"]
    for w in widths:
      c = at.get((w, y))
      text = _st(c["success_rate"], c["mean_time_s"]) if c else "–"
      ref = paper.grid_cell(w, y) if with_paper else None
      row.append(text + (f" (paper {_st(*ref)})" if ref else ""))
    lines.append("| " + " | ".join(row) + " |")
  avg = ["Average"]
  paper_yaws = all(paper.yaw_label(y) for y in yaws) and len(yaws) == len(paper.YAWS)
  for w in widths:
    col = [at[(w, y)] for y in yaws if (w, y) in at]
    times = [c["mean_time_s"] for c in col if _finite(c["mean_time_s"])]
    text = _st(float(np.mean([c["success_rate"] for c in col])),
               float(np.mean(times)) if times else None)
    ref = paper.grid_average(w) if with_paper and paper_yaws else None
    avg.append(text + (f" (paper {_st(*ref)})" if ref else ""))
  lines.append("| " + " | ".join(avg) + " |")
  return lines


def _pooled(cells: list[dict], metric: str) -> float | None:
  eps = [e for c in cells for e in c["per_episode"]]
  if metric == "success_rate":
    return float(np.mean([e["success"] for e in eps])) if eps else None
  values = [e.get(metric) for e in eps if (e["success"] or metric != "time_to_open_s")]
  values = [v for v in values if _finite(v)]
  return float(np.mean(values)) if values else None


def comparison(result: dict, opening: str) -> dict | None:
  """APF vs RL over the doors both ran: metric -> (APF, RL), pooled over episodes; peaks are
  the mean of each episode's peak; time over successful episodes. RL is ``rl-c`` (the same
  simulator as APF) where it ran, else ``rl-mjx`` (no wrist force/torque there)."""
  by = {k: [c for c in result["cells"] if (c["controller"], c["opening"]) == (k, opening)]
        for k in ("apf", "rl-c", "rl-mjx")}
  rl = "rl-c" if by["rl-c"] else "rl-mjx"
  common = {(c["width"], c["yaw"]) for c in by["apf"]} & {(c["width"], c["yaw"]) for c in by[rl]}
  if not common:
    return None
  pick = lambda k: [c for c in by[k] if (c["width"], c["yaw"]) in common]
  return {"doors": sorted(common), "rl": rl,
          "rows": {m: (_pooled(pick("apf"), m), _pooled(pick(rl), m))
                   for m, _, _ in COMPARISON_ROWS}}


def _num(x, digits=3) -> str:
  if not _finite(x):
    return "–"
  return f"{x:.{digits}g}" if abs(x) < 1 else f"{x:.2f}"


def comparison_table(comp: dict) -> list[str]:
  lines = ["| metric | APF | RL | APF/RL | paper APF | paper RL | paper APF/RL |",
           "|---|---:|---:|---:|---:|---:|---:|"]
  for metric, label, unit in COMPARISON_ROWS:
    apf, rl = comp["rows"][metric]
    ratio = apf / rl if _finite(apf) and _finite(rl) and rl != 0 else None
    p_apf, p_rl = paper.REAL_WORLD.get(metric, (None, None))
    p_ratio = paper.real_world_ratio(metric)
    name = f"{label} ({unit})" if unit else label
    lines.append(f"| {name} | {_num(apf)} | {_num(rl)} | {_num(ratio)} | {_num(p_apf)} | "
                 f"{_num(p_rl)} | {_num(p_ratio)} |")
  return lines


def markdown(result: dict) -> str:
  meta, cfg = result["meta"], result["meta"]["config"]
  out = [f"# Benchmark: {', '.join(cfg['controllers'])}", "",
         f"{meta['date']}, commit {meta['commit']}, {meta['cpu']}; {cfg['episodes']} episode(s) "
         f"per cell (seeds {cfg['seed']}…{cfg['seed'] + cfg['episodes'] - 1}), at most "
         f"{cfg['steps']} steps of 0.2 s, {cfg['handle']} handle."]
  if meta.get("command"):
    out.append(f"Command: `{meta['command']}`")
  if meta.get("policy"):
    pol = meta["policy"]
    trained = f", trained on {pol['env']}" if pol.get("env") else ""
    out.append(f"Policy: `{pol['path']}` (checksum {str(pol['checksum'])[:12]}{trained})")
  out += ["", "Cells: success rate / mean time to open (s) over the successful episodes."]
  for controller, opening in groups(result):
    cells = [c for c in result["cells"] if (c["controller"], c["opening"]) == (controller, opening)]
    with_paper = (controller in RL and opening == paper.GRID_OPENING
                  and cfg["handle"] == "lever")
    out += ["", f"## {controller}, {opening}", ""]
    if with_paper:
      out += ["In brackets: the paper's RL policy in simulation (Push-CCW, SPEC §8).", ""]
    out += grid_table(cells, with_paper)
    wall = meta.get("wall_s", {}).get(f"{controller}/{opening}")
    if wall is not None:
      out += ["", f"{len(cells)} cells × {cfg['episodes']} episode(s) in {wall:.1f} s."]
  for opening in cfg["openings"]:
    comp = comparison(result, opening)
    if comp is None:
      continue
    where = ("on the MuJoCo C robot" if comp["rl"] == "rl-c"
             else "(APF on the MuJoCo C robot, RL in MJX: peaks over every substep there, no means)")
    out += ["", f"## APF versus RL {where}, {opening}", "",
            f"Over the {len(comp['doors'])} door(s) both ran, all episodes pooled; a peak is the "
            "mean of each episode's peak; time over the successful episodes. The paper's "
            "columns: its real robot, Push-CCW 0.9 m lever door.", ""]
    out += comparison_table(comp)
  return "\n".join(out) + "\n"


def plot(result: dict, path) -> None:
  """Heatmaps of success and time to open, one row per controller × opening."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  rows = groups(result)
  fig, axes = plt.subplots(len(rows), 2, figsize=(10, 3.2 * len(rows)), squeeze=False)
  for (controller, opening), (ax_s, ax_t) in zip(rows, axes):
    cells = [c for c in result["cells"] if (c["controller"], c["opening"]) == (controller, opening)]
    widths, yaws = _axes(cells)
    sr = np.full((len(yaws), len(widths)), np.nan)
    t = np.full_like(sr, np.nan)
    for c in cells:
      i, j = yaws.index(c["yaw"]), widths.index(c["width"])
      sr[i, j] = c["success_rate"]
      t[i, j] = c["mean_time_s"] if _finite(c["mean_time_s"]) else np.nan
    t_max = result["meta"]["config"]["steps"] * 0.2  # the episode's length (s)
    for ax, data, title, cmap, lim in ((ax_s, sr, "success rate", "RdYlGn", (0, 1)),
                                       (ax_t, t, "time to open (s)", "viridis_r", (0, t_max))):
      im = ax.imshow(data, cmap=cmap, vmin=lim[0], vmax=lim[1], aspect="auto")
      for (i, j), v in np.ndenumerate(data):
        ax.text(j, i, "–" if np.isnan(v) else f"{v:.2f}" if ax is ax_s else f"{v:.1f}",
                ha="center", va="center", fontsize=9)
      ax.set_xticks(range(len(widths)), [f"{w:g}" for w in widths])
      ax.set_yticks(range(len(yaws)), [f"{y:+.2f}" for y in yaws])
      ax.set_xlabel("door width (m)")
      ax.set_ylabel("initial yaw (rad)")
      ax.set_title(f"{controller}, {opening}: {title}")
      fig.colorbar(im, ax=ax)
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


def write_all(result: dict, out_dir) -> dict[str, pathlib.Path]:
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  paths = {"json": out / "grid.json", "md": out / "grid.md", "png": out / "grid.png"}
  paths["json"].write_text(json.dumps(_clean(result), indent=1, allow_nan=False), encoding="utf-8")
  paths["md"].write_text(markdown(result), encoding="utf-8")
  plot(result, paths["png"])
  return paths
