"""One full-pipeline run with an RL ST4, traced period by period from the hand-over on.

``python experiments/trace_pipeline.py OPENING HANDLE WIDTH POLICY.npz [SEED] [--apf-set
GROUP.KNOB=VALUE ...]`` runs ``run_task`` on the full-scene robot (renderer masks, the shipped APF
config with its wrist guard, changed as ``--apf-set`` says, as in ``apf_benchmark``) and
prints, for every control period from just before ST4: the door angle, the wrist force and
torque (norms, and the torque in the sensor frame), the base pose, the joint velocities, and
in ST4 the policy's own action and the command the guard let through; then
the first collision (when, which geoms, how deep) and the subtask it fell in. It shows how an
ST4 ends, and where a run is lost, where the grid benchmark only says that it was.
``--plot FILE.png`` draws the run from above: the base's footprint every second, coloured
by subtask, over the walls and the leaf as they stand at the end.
"""
import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjxdoor.onboard import Policy, segmentation as seg  # noqa: E402
from mjxdoor.onboard.apf.config import APFConfig  # noqa: E402
from mjxdoor.onboard.apf.task import run_task  # noqa: E402
from mjxdoor.sim import full_scene  # noqa: E402
from mjxdoor.sim.apf_benchmark import apf_changes  # noqa: E402


def plot_top_view(path, robot, rows, records, title):
  """The base's footprint from above every second, coloured by subtask; walls and leaf."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  from matplotlib.patches import Polygon

  from mjxdoor import robot_spec as rs
  fig, ax = plt.subplots(figsize=(7, 6))
  m, d = robot.m, robot.d
  for name in ("wall_left", "wall_right", "leaf"):
    g = m.geom(name).id
    half, centre, rot = m.geom_size[g][:2], d.geom_xpos[g][:2], d.geom_xmat[g].reshape(3, 3)[:2, :2]
    corners = centre + np.array([[sx, sy] for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]) * half @ rot.T
    ax.add_patch(Polygon(corners, closed=True, color="saddlebrown" if name == "leaf" else "grey"))
  ends = np.cumsum([rec.duration_s for rec in records])
  colours = dict(zip(("ST1", "ST2", "ST3", "ST4", "PASS", "DRIVE"), plt.cm.tab10.colors))
  shape = np.array([[rs.BASE_LENGTH_FRONT, rs.ROBOT_WIDTH / 2], [rs.BASE_LENGTH_FRONT, -rs.ROBOT_WIDTH / 2],
                    [-rs.BASE_LENGTH_REAR, -rs.ROBOT_WIDTH / 2], [-rs.BASE_LENGTH_REAR, rs.ROBOT_WIDTH / 2]])
  seen = set()
  for time_s, *_, base, _ in rows[::5]:  # every second at 0.2 s periods
    name = next((rec.name for rec, end in zip(records, ends) if time_s <= end + 1e-9), records[-1].name)
    c, s = np.cos(base[2]), np.sin(base[2])
    ax.add_patch(Polygon(base[:2] + shape @ np.array([[c, s], [-s, c]]), closed=True, fill=False,
                         color=colours[name], lw=0.8, label=None if name in seen else name))
    seen.add(name)
  ax.set_xlim(-2.2, 1.6)
  ax.set_ylim(-1.5, 1.5)
  ax.set_aspect("equal")
  ax.set_xlabel("x, door frame (m)")
  ax.set_ylabel("y (m)")
  ax.set_title(title, fontsize=9)
  ax.legend(loc="lower left", fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main(opening, handle, width, policy, seed=0, changes=None, plot=None):
  cfg = APFConfig().with_changes(changes or {})
  robot = seg.with_masks(full_scene.make_robot(opening, handle, float(width), int(seed),
                                               control_dt=cfg.control_dt), "renderer", None)
  rows, t = [], [0.0]
  policy = Policy.load(policy)
  actions, commands = {}, {}
  act, command = policy.act, robot.command

  def logged_act(obs, door_signs=None):
    a = act(obs, door_signs)
    actions[len(rows)] = a
    return a

  def logged_command(qd, v, omega):
    commands[len(rows)] = np.r_[qd, v, omega]
    return command(qd, v, omega)

  policy.act, robot.command = logged_act, logged_command
  first_hit, contacts = [], robot._contacts  # pylint: disable=protected-access

  def noting_collision():
    hit, pressed = contacts()
    if hit and not first_hit:
      m, c = robot.m, robot.d.contact
      name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))
      first_hit.append((t[0], sorted({(name(c.geom1[i]), name(c.geom2[i]), round(1e3 * float(c.dist[i]), 2))
                                      for i in np.nonzero(c.dist[:robot.d.ncon] < 0)[0]})))
    return hit, pressed

  robot._contacts = noting_collision  # pylint: disable=protected-access

  def on_step():
    t[0] += cfg.control_dt
    force, torque = robot.wrist_wrench()
    _, qd, _ = robot.joint_states()
    rows.append((t[0], robot.door_angle(), np.linalg.norm(force), np.linalg.norm(torque),
                 torque, robot.odometry()[0], qd))

  task = run_task(robot, cfg, policy=policy, on_step=on_step, seed=int(seed))
  print(task.state, task.reason)
  before_st4 = 0.0
  for rec in task.records:
    print(f"{rec.name} {rec.outcome} {rec.duration_s:.1f} s")
    if rec.name == "ST4":
      break
    before_st4 += rec.duration_s
  np.set_printoptions(precision=2, suppress=True)
  for i, (time_s, angle, f, tau, tau_s, base, qd) in enumerate(rows):
    if time_s >= before_st4 - 0.6:
      print(f"t={time_s:5.1f} s  angle={angle:.2f}  F={f:5.1f} N  T={tau:5.1f} N·m  "
            f"torque(sensor)={tau_s}  base={base}  qd={qd}")
      if i in actions:  # this period's command came from the policy (ST4)
        print(f"    action={actions[i]}  sent={commands[i]}")
  if first_hit:
    when, contacts = first_hit[0]
    ends = np.cumsum([rec.duration_s for rec in task.records])
    during = next((rec.name for rec, end in zip(task.records, ends) if when <= end + 1e-9), "?")
    print(f"first collision in the period ending at t={when + cfg.control_dt:.1f} s ({during}): "
          + ", ".join(f"{a} / {b} {depth} mm" for a, b, depth in contacts))
  else:
    print("no collision")
  if plot:
    plot_top_view(plot, robot, rows, task.records,
                  f"{opening} {handle} {width} m, seed {seed}: {task.state} {task.reason}"
                  + (", collision" if first_hit else ""))
    print(f"top view: {plot}")


if __name__ == "__main__":
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("opening", choices=["push_ccw", "push_cw", "pull_ccw", "pull_cw"])
  p.add_argument("handle", choices=["lever", "knob", "bar"])
  p.add_argument("width", type=float, help="door width (m)")
  p.add_argument("policy", help="an exported policy (.npz)")
  p.add_argument("seed", type=int, nargs="?", default=0, help="start pose")
  p.add_argument("--apf-set", action="append", default=[], metavar="GROUP.KNOB=VALUE",
                 help="change an APFConfig knob, e.g. guard.rl_guard_force=0 (repeatable)")
  p.add_argument("--plot", metavar="FILE.png", help="draw the run from above")
  a = p.parse_args()
  main(a.opening, a.handle, a.width, a.policy, a.seed, apf_changes(a.apf_set), a.plot)
