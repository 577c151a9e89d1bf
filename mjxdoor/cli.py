"""The ``mjxdoor`` command line."""
from __future__ import annotations

import argparse
import sys

from mjxdoor.robot_spec import SUPPORTED_DOOR_WIDTHS
from mjxdoor.sim.apf_cli import door_width


def _throughput(args) -> int:
  from mjxdoor import throughput
  results = []
  for n in args.num_envs:
    for impl in args.impl:
      result = throughput.measure(args.env, num_envs=n, steps=args.steps, chunk=args.chunk,
                                  seed=args.seed, progress=not args.quiet, impl=impl)
      results.append(result)
      print(result.summary())
      if args.json:
        with open(args.json, "a", encoding="utf-8") as f:
          f.write(throughput.to_json(result) + "\n")
  for line in throughput.ratios(results):
    print(line)
  return 0


def _train(args) -> int:
  if args.distributed:  # before anything else initialises JAX
    from mjxdoor import distributed
    distributed.initialize(args.coordinator, args.num_processes, args.process_id)
  from agents.sac import runner
  from mjxdoor import experiment
  if args.resume:
    result = runner.train(None, args.resume, resume=True, progress=not args.quiet,
                          from_checkpoint=args.from_checkpoint)
  else:
    if args.from_checkpoint is not None:
      print("mjxdoor: error: --from-checkpoint goes with --resume DIR", file=sys.stderr)
      return 2
    if not args.experiment:
      print("mjxdoor: error: train needs an EXPERIMENT (or --resume DIR)", file=sys.stderr)
      return 2
    cfg = experiment.load(args.experiment, args.set)
    out = args.out or f"runs/{cfg.name}"
    result = runner.train(cfg, out, progress=not args.quiet)
  if args.distributed and not distributed.is_primary():
    return 0
  print(f"{result['env_steps']:,} environment steps, {result['grad_steps']:,} gradient steps "
        f"in {result['wall_s']:.0f} s")
  if "grid" in result:
    print(result["grid"])
  return 0


def _compare_brax(args) -> int:
  from mjxdoor import compare_brax
  curve = compare_brax.run_brax_sac(args.env, args.budget_s, args.out,
                                    num_timesteps=args.num_timesteps, num_evals=args.num_evals)
  if args.ours:
    compare_brax.plot_comparison(f"{args.ours}/eval.csv", curve, f"{args.out}/comparison.png")
  return 0


def _export(args) -> int:
  from agents.sac import runner
  path = runner.export_checkpoint(args.run_dir, args.checkpoint, args.out)
  print(f"wrote {path}")
  return 0


def _resign(args) -> int:
  from mjxdoor.onboard import npzfile
  path = npzfile.resign(args.file, args.out)
  print(f"wrote {path}: its checksum now covers the metadata and the arrays")
  return 0


def _bench_onboard(args) -> int:
  from mjxdoor.onboard import bench
  print(bench.report(bench.measure(args.policy, args.calls)))
  return 0


def _run_policy(args) -> int:
  from mjxdoor.onboard import Policy
  from mjxdoor.sim import run_policy
  from mjxdoor import door_model
  policy = Policy.load(args.policy)
  door = door_model.of(args.door_dynamics, args.width, args.seed)
  print(f"door: {door.describe(args.width)}")
  result = run_policy.run_episode(policy, args.width, args.yaw, args.door, seed=args.seed,
                                  video=args.video, door=door)
  print(result.summary() + (f"\nstopped: {result.stopped}" if result.stopped else ""))
  return 0


def _sim2sim(args) -> int:
  import json
  from mjxdoor.benchmark import sim2sim
  r = sim2sim.measure(args.policy, episodes=args.episodes, opening=args.door,
                      lidar_rays_per_sector=args.lidar_rays,
                      collision_revokes_success=not args.paper_success,
                      door_dynamics=args.door_dynamics)
  print(sim2sim.report(r))
  if args.json:
    with open(args.json, "w", encoding="utf-8") as f:
      json.dump(r, f, indent=1)
  return 0


def _train_seg(args) -> int:
  from mjxdoor.seg import config, train
  cfg = config.load(args.experiment, args.set)
  result = train.train(cfg, args.out or f"runs/{cfg.name}", log=(lambda *_: None) if args.quiet else print)
  h = result["heldout"]
  print(f"{result['steps']} steps in {result['train_s']:.0f} s; held-out IoU {h['iou_mean']:.3f} "
        f"(pooled {h['iou_pooled']:.3f}), class accuracy {h['class_accuracy']:.3f}; "
        f"wrote {result['export']}")
  return 0


def _positive(value: str) -> int:
  n = int(value)
  if n < 1:
    raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
  return n


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(prog="mjxdoor", description=__doc__)
  sub = parser.add_subparsers(dest="command", required=True)
  tp = sub.add_parser("throughput", help="environment steps/s with random actions")
  tp.add_argument("--env", default="door_push_ccw", help="registered environment name")
  tp.add_argument("--num-envs", type=_positive, nargs="+", default=[64],
                  help="parallel worlds (several values run one after another)")
  tp.add_argument("--steps", type=_positive, default=100, help="control steps per world")
  tp.add_argument("--chunk", type=_positive, default=10, help="control steps per jitted call")
  tp.add_argument("--seed", type=int, default=0)
  tp.add_argument("--impl", nargs="+", default=["jax"], choices=["jax", "warp"],
                  help="MJX backends (physics.impl) to measure at each batch size")
  tp.add_argument("--json", help="append one JSON line per measurement to this file")
  tp.add_argument("--quiet", action="store_true", help="no progress bar")
  tp.set_defaults(func=_throughput)
  tr = sub.add_parser("train", help="train SAC on an experiment file")
  tr.add_argument("experiment", nargs="?", help="a file in experiments/ (name or path)")
  tr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="override a config value, e.g. train.num_envs=64 (repeatable)")
  tr.add_argument("--out", help="run directory (default runs/<experiment name>)")
  tr.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
  tr.add_argument("--from-checkpoint", type=int, metavar="STEP",
                  help="with --resume: continue from this checkpoint instead of the newest "
                       "(e.g. when the newest is damaged); newer ones are moved to "
                       "DIR/set_aside/, never deleted")
  tr.add_argument("--quiet", action="store_true")
  tr.add_argument("--distributed", action="store_true",
                  help="multi-host: join the other processes through jax.distributed (one "
                       "process per host; found from the cluster or JAX_* variables)")
  tr.add_argument("--coordinator", metavar="HOST:PORT",
                  help="with --distributed: process 0's address")
  tr.add_argument("--num-processes", type=_positive, help="with --distributed")
  tr.add_argument("--process-id", type=int, help="with --distributed: this process's index")
  tr.set_defaults(func=_train)
  cb = sub.add_parser("compare-brax", help="train brax's own SAC for a wall-clock budget")
  cb.add_argument("--env", default="door_push_ccw")
  cb.add_argument("--budget-s", type=float, default=600.0, help="wall-clock budget (s)")
  cb.add_argument("--out", default="runs/brax_sac")
  cb.add_argument("--ours", help="our run directory, to plot both curves in one figure")
  # brax checks the budget only when it evaluates: evaluations every 50 k steps keep the
  # overshoot to about a minute of its speed on one GPU.
  cb.add_argument("--num-timesteps", type=_positive, default=3_000_000,
                  help="brax's num_timesteps (it evaluates every num_timesteps/num_evals)")
  cb.add_argument("--num-evals", type=_positive, default=60)
  cb.set_defaults(func=_compare_brax)
  ex = sub.add_parser("export", help="write a run's policy as numpy weights (.npz)")
  ex.add_argument("run_dir")
  ex.add_argument("--checkpoint", type=int, help="checkpoint step (default: the latest)")
  ex.add_argument("--out", help="output file (default RUN_DIR/policy.npz)")
  ex.set_defaults(func=_export)
  rs = sub.add_parser("resign", help="convert a policy, segmentation or hand-over file of the "
                      "older container (checksum over the arrays only) to the current one")
  rs.add_argument("file")
  rs.add_argument("--out", required=True, help="the converted file (must not exist yet)")
  rs.set_defaults(func=_resign)
  bo = sub.add_parser("bench-onboard", help="latency of the numpy policy on this CPU")
  bo.add_argument("--policy", help="an exported policy (default: random weights, same sizes)")
  bo.add_argument("--calls", type=_positive, default=20000)
  bo.set_defaults(func=_bench_onboard)
  rp = sub.add_parser("run-policy", help="an exported policy on the simulated robot (MuJoCo C)")
  rp.add_argument("--policy", required=True)
  rp.add_argument("--width", type=door_width, default=1.0,
                  help="door width (m), %.1f–%.1f" % SUPPORTED_DOOR_WIDTHS)
  rp.add_argument("--yaw", type=float, default=0.0, help="initial base yaw (rad)")
  rp.add_argument("--door", default="push_ccw", choices=["push_ccw", "push_cw", "pull_ccw", "pull_cw"])
  rp.add_argument("--seed", type=int, default=0, help="LiDAR noise and, for real doors, the door")
  rp.add_argument("--door-dynamics", default="real", choices=["real", "fixed"],
                  help="real: a door drawn from real hardware's ranges by --seed; fixed: no closer")
  rp.add_argument("--video", help="write the episode to this .gif (or .mp4 with imageio-ffmpeg)")
  rp.set_defaults(func=_run_policy)
  ss = sub.add_parser("sim2sim", help="a policy's grid success in MJX and on the MuJoCo C robot")
  ss.add_argument("--policy", required=True)
  ss.add_argument("--episodes", type=_positive, default=4, help="episodes per grid cell")
  ss.add_argument("--door", default="push_ccw", choices=["push_ccw", "push_cw", "pull_ccw", "pull_cw"])
  ss.add_argument("--json", help="write the per-cell results here")
  ss.add_argument("--lidar-rays", type=_positive, help="LiDAR beams per sector in MJX (default: the env's)")
  ss.add_argument("--paper-success", action="store_true",
                  help="count a door opened before any collision a success, whatever happens "
                       "after (default: any collision fails the episode)")
  ss.add_argument("--door-dynamics", default="real", choices=["real", "fixed"])
  ss.set_defaults(func=_sim2sim)
  from mjxdoor.sim import apf_cli, compare  # apf, compare
  apf_cli.add_parser(sub)
  compare.add_parser(sub)
  ts = sub.add_parser("train-seg", help="train the handle segmentation network (ST1)")
  ts.add_argument("experiment", help="a segmentation experiment file, e.g. seg_handles")
  ts.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="override a config value, e.g. train.steps=100 (repeatable)")
  ts.add_argument("--out", help="run directory (default runs/<experiment name>)")
  ts.add_argument("--quiet", action="store_true")
  ts.set_defaults(func=_train_seg)
  from mjxdoor.benchmark import cli as benchmark_cli  # benchmark, render
  benchmark_cli.add_commands(sub)
  from mjxdoor import pipeline  # run
  pipeline.add_command(sub)
  return parser


COMPILING_COMMANDS = ("train", "throughput", "benchmark", "run", "compare-brax", "sim2sim",
                      "train-seg")
"""Commands that compile XLA programs: they keep them in the persistent cache
(``mjxdoor.compile_cache``)."""


def main(argv: list[str] | None = None) -> int:
  import mjxdoor  # noqa: F401  (XLA CPU flag before JAX starts)
  try:
    args = build_parser().parse_args(argv)
  except SystemExit as e:  # argparse printed the usage error (or --help): its exit status
    return int(e.code or 0)
  if args.command == "throughput":
    import envs
    if args.env not in envs.names():
      print(f"mjxdoor: error: unknown environment {args.env!r}; registered: {envs.names()}",
            file=sys.stderr)
      return 2
  if args.command in COMPILING_COMMANDS:
    from mjxdoor import compile_cache
    compile_cache.enable()
  try:
    return args.func(args)
  except (ValueError, FileNotFoundError, FileExistsError) as e:  # bad config, missing run or checkpoint
    print(f"mjxdoor: error: {e}", file=sys.stderr)
    return 2


if __name__ == "__main__":
  sys.exit(main())
