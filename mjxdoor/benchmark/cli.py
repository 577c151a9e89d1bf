"""The ``benchmark`` and ``render`` subcommands (registered by ``mjxdoor.cli``)."""
from __future__ import annotations

import shlex

from mjxdoor.benchmark.config import CONTROLLERS
from mjxdoor.sim.apf_cli import door_width

OPENINGS = ["push_ccw", "push_cw", "pull_ccw", "pull_cw"]


def command_line(args, positional: tuple[str, ...] = ()) -> str:
  """The command, rebuilt from the parsed arguments (whoever called ``mjxdoor.cli.main``)."""
  words = ["mjxdoor", args.command, *(str(getattr(args, p)) for p in positional)]
  for key, value in vars(args).items():
    if key in ("func", "command", *positional) or value in (None, False, []):
      continue
    flag = "--" + key.replace("_", "-")
    if value is True:
      words.append(flag)
    elif isinstance(value, list) and key == "set":
      words += [w for v in value for w in (flag, str(v))]
    elif isinstance(value, list):
      words += [flag, *map(str, value)]
    else:
      words += [flag, str(value)]
  return " ".join(shlex.quote(w) for w in words)


def _flags(args) -> dict:
  names = {"controllers": "controllers", "widths": "widths", "yaws": "yaws",
           "episodes": "episodes", "openings": "opening", "handle": "handle", "steps": "steps",
           "seed": "seed", "policy": "policy", "start_postures": "start_postures",
           "door_dynamics": "door_dynamics", "hold_time": "hold_time"}
  return {k: getattr(args, a, None) for k, a in names.items()}


def _benchmark(args) -> int:
  from mjxdoor import benchmark
  cfg = benchmark.load(args.config, args.set, **_flags(args))
  result = benchmark.run(cfg, args.out, progress=not args.quiet, video_dir=args.video,
                         command=command_line(args))
  from mjxdoor.benchmark import report
  print(report.markdown(result))
  print(f"wrote {args.out}/grid.json, grid.md, grid.png")
  return 0


def _render(args) -> int:
  from mjxdoor import benchmark
  from mjxdoor.benchmark.runner import cell_record
  cfg = benchmark.load(None, (), **_flags(args) | {"controllers": [args.controller],
                                                   "widths": [args.width], "yaws": [args.yaw]})
  ep = benchmark.episode_video(args.controller, cfg, args.width, args.yaw, args.out)
  c = cell_record(args.controller, cfg.openings[0], cfg.handle, args.width, args.yaw, [ep])
  t = f"{c['mean_time_s']:.1f} s" if c["mean_time_s"] is not None else "–"
  print(f"{args.controller}, {cfg.openings[0]}, {args.width:g} m, yaw {args.yaw:+.2f}, seed "
        f"{cfg.seed}: success {bool(c['success_rate'])}, time to open {t}, collision "
        f"{bool(c['collision_rate'])}; wrote {args.out}")
  return 0


def _grid_args(p, controllers: bool = True) -> None:
  if controllers:
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help=f"default: rl-c apf; any of {', '.join(CONTROLLERS)}")
    p.add_argument("--widths", nargs="+", type=door_width, metavar="M",
                   help="door widths (default: the paper's 0.75 0.9 1.0 1.25)")
    p.add_argument("--yaws", nargs="+", type=float, metavar="RAD",
                   help="initial base yaws (default: the paper's -0.3 0 0.3)")
    p.add_argument("--episodes", type=int, help="seeded episodes per cell (default 10)")
    p.add_argument("--opening", nargs="+", metavar="TYPE",
                   help=f"opening type(s), default push_ccw; any of {', '.join(OPENINGS)}")
  else:
    p.add_argument("--opening", metavar="TYPE", type=lambda s: [s],
                   help=f"default push_ccw; one of {', '.join(OPENINGS)}")
  p.add_argument("--handle", help="lever (default), knob or bar")
  p.add_argument("--door-dynamics", choices=["real", "fixed"],
                 help="real (default): each episode's door drawn from real hardware's ranges "
                      "(closer, hinge, mass); fixed: every door alike, no closer")
  p.add_argument("--steps", type=int, help="control steps of 0.2 s per episode (default 100)")
  p.add_argument("--hold-time", type=float, metavar="S",
                 help="seconds the robot holds the opened door, its commands ended, before "
                      "the episode is judged (default 0.6; 0: judged at the open angle)")
  p.add_argument("--seed", type=int, help="seed of the first episode (default 0)")
  p.add_argument("--policy", help="exported .npz or run directory (default: "
                                  "artifacts/door_push_ccw.npz)")
  p.add_argument("--start-postures", metavar="FILE",
                 help="rl-mjx only: start every episode where APF's ST1-ST3 leave the arm "
                      "(e.g. artifacts/handover_postures.npz)")


def add_commands(sub) -> None:
  bm = sub.add_parser("benchmark", help="controllers over the width × yaw grid (grid.json/md/png)")
  bm.add_argument("--config", metavar="FILE",
                  help="a TOML file (e.g. in experiments/) whose [benchmark] table sets the grid")
  _grid_args(bm)
  bm.add_argument("--set", action="append", default=[], metavar="benchmark.KEY=VALUE",
                  help="override a [benchmark] value, e.g. benchmark.episodes=8 (repeatable)")
  bm.add_argument("--out", default="runs/benchmark", help="output directory")
  bm.add_argument("--video", metavar="DIR", help="also write each C controller's first episode "
                                                 "of every cell as a GIF here")
  bm.add_argument("--quiet", action="store_true", help="no progress bar")
  bm.set_defaults(func=_benchmark)
  rd = sub.add_parser("render", help="a video of one episode (rl-c or apf on the MuJoCo C robot)")
  rd.add_argument("--controller", default="rl-c", choices=["rl-c", "apf"])
  rd.add_argument("--width", type=door_width, default=0.9, help="door width (m)")
  rd.add_argument("--yaw", type=float, default=0.0, help="initial base yaw (rad)")
  _grid_args(rd, controllers=False)
  rd.add_argument("--out", default="episode.gif", help=".gif (or .mp4 with imageio-ffmpeg)")
  rd.set_defaults(func=_render)

