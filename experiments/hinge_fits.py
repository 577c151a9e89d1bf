"""How far each hinge fit of a pull door lands, over many pulls (docs/BENCHMARKS.md, "Then
the hinge of a pull door from two fits").

``python experiments/hinge_fits.py [--policy P.npz] [--widths …] [--seeds …] [--workers N]``
runs the full pipeline on every pull door (2 openings × 3 handles × widths × seeds) up to
the moment ``PullThenPush`` lets go, once with APF's own pull and once with the policy's
(``--policy``; default the guard-trained generalist the finding used, a test fixture now),
and prints, per fit, the hinge's distance from the true one and the leaf width it implies
against the true width: the circle held on the hinge line, the free circle (where it passes
``fit_path``'s checks), the wider of the two (what ``fit_path`` takes) and the estimate the
run itself used.
"""
import argparse
import os
from multiprocessing import Pool

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


class _Released(Exception):
  pass


def _one(job):
  opening, handle, width, seed, policy_file = job
  from mjxdoor import scene
  from mjxdoor.door_types import OpeningType
  from mjxdoor.onboard import Policy, segmentation as seg
  from mjxdoor.onboard.apf import pull_then_push as ptp
  from mjxdoor.onboard.apf.config import APFConfig
  from mjxdoor.onboard.apf.task import run_task
  from mjxdoor.sim import full_scene
  cfg = APFConfig()
  robot = seg.with_masks(full_scene.make_robot(opening, handle, width, seed, control_dt=cfg.control_dt),
                         "renderer", None)
  seen = {}
  track = getattr(ptp.PullThenPush, "_untraced", ptp.PullThenPush.track_pull)
  ptp.PullThenPush._untraced = track

  def traced(self, r):
    note = track(self, r)
    if self.phase == "release":
      seen.update(path=np.array(self.path), arc=self.arc, used=self.hinge.copy())
      raise _Released
    return note

  ptp.PullThenPush.track_pull = traced
  try:
    run_task(robot, cfg, policy=Policy.load(policy_file) if policy_file else None, seed=seed)
  except _Released:
    pass
  kind = OpeningType.parse(opening)
  seen["true"] = np.array(scene.door_layout(width, kind.psi_x, kind.psi_y)["hinge"][:2])
  return job, seen


def _fits(seen):
  """Hinge estimates (2,) by name, NaN where a fit is refused."""
  from mjxdoor.onboard.apf import door_arc
  arc, path = seen["arc"], seen["path"]
  nan = np.full(2, np.nan)
  held = arc._arc_of(path, door_arc.fit_circle(path, arc.hinge_x))  # pylint: disable=protected-access
  free = arc._arc_of(path, door_arc.fit_circle(path))  # pylint: disable=protected-access
  taken = arc.fit_path(path)
  return {"held": held[0] if held else nan, "free": free[0] if free else nan,
          "taken": taken[0] if taken else nan, "used by the run": seen["used"]}


def main():
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--policy", default="tests/fixtures/door_any_handover_guard.npz")
  p.add_argument("--widths", type=float, nargs="+", default=[0.75, 0.9, 1.1, 1.25, 1.5])
  p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
  p.add_argument("--workers", type=int, default=2)
  a = p.parse_args()
  jobs = [(o, h, w, s, pol) for pol in (a.policy, None) for o in ("pull_cw", "pull_ccw")
          for h in ("lever", "knob", "bar") for w in a.widths for s in a.seeds]
  with Pool(a.workers) as pool:
    results = pool.map(_one, jobs, chunksize=1)
  names = ("held", "free", "taken", "used by the run")
  off, narrow = {n: [] for n in names}, {n: [] for n in names}
  for (_, _, width, _, _), seen in results:
    for name, hinge in _fits(seen).items():
      off[name].append(np.linalg.norm(hinge - seen["true"]))
      narrow[name].append(2 * abs(hinge[1]) - width)  # the leaf width PullThenPush takes
  print(f"{len(results)} pulls to the release")
  print("| fit | hinge off, median (m) | > 5 cm | leaf width error, min … max (m) | > 3 cm too narrow | refused |")
  print("|---|---:|---:|---:|---:|---:|")
  for name in names:
    d, w = np.array(off[name]), np.array(narrow[name])
    print(f"| {name} | {np.nanmedian(d):.3f} | {int(np.sum(d > 0.05))} | {np.nanmin(w):+.3f} … "
          f"{np.nanmax(w):+.3f} | {int(np.sum(w < -0.03))} | {int(np.isnan(d).sum())} |")


if __name__ == "__main__":
  main()
