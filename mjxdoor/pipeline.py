"""``mjxdoor run EXPERIMENT``: train (which exports the policy) → benchmark, gathered in one
run directory.

The experiment file's ``[experiment]``, ``[env]``, ``[sac]`` and ``[train]`` tables drive the
training (``agents.sac.runner``), its optional ``[benchmark]`` table the benchmark
(``mjxdoor.benchmark``). Unless that table says otherwise the benchmark grid is the
experiment's evaluation grid (``train.eval_widths`` × ``train.eval_yaws``) on its door, with
the RL policy in MJX and on the MuJoCo C robot. Both configs are checked before anything
compiles. The run directory ends up holding:

  config.toml  benchmark.toml  metrics.csv  eval.csv  eval_grid.json  curves.png  tb/
  checkpoints/  policy.npz  grid.json  grid.md  grid.png  run.json
"""
from __future__ import annotations

import json
import pathlib
import time

from mjxdoor import experiment
from mjxdoor.benchmark import config as bconfig
from mjxdoor.benchmark.cli import command_line

DEFAULT_CONTROLLERS = ("rl-mjx", "rl-c")


def load(name: str, sets=()) -> tuple[experiment.ExperimentConfig, bconfig.BenchmarkConfig]:
  """Both configs of an experiment file with ``--set`` values (``benchmark.*`` go to the
  benchmark, the rest to training); ``ValueError`` naming the first problem."""
  bench_sets, train_sets = bconfig.split_sets(sets)
  cfg = experiment.load(name, train_sets)
  import envs.registry
  env_cfg = envs.registry.config(cfg.env, **cfg.env_overrides)
  if env_cfg is None:
    raise ValueError(f"environment {cfg.env!r} has no door to benchmark; use a door_* env")
  base = bconfig.BenchmarkConfig(
      controllers=DEFAULT_CONTROLLERS, widths=cfg.train.eval_widths, yaws=cfg.train.eval_yaws,
      episodes=cfg.train.eval_episodes, openings=tuple(o.value for o in env_cfg.openings),
      handle=env_cfg.handle, steps=env_cfg.episode.steps, seed=cfg.train.seed)
  table = {**bconfig.read_table(name), **bench_sets}
  if "policy" in table:
    raise ValueError("[benchmark] policy: `mjxdoor run` benchmarks the policy it trains")
  bench = bconfig.from_dict(table, base)
  if "apf" in bench.controllers:
    from mjxdoor.benchmark.controllers import apf_function
    apf_function()
  return cfg, bench


def run(name: str, sets=(), out=None, progress: bool = True, command: str | None = None) -> dict:
  """Train, export and benchmark ``name``; returns the stage times and the benchmark result."""
  from agents.sac import runner
  from mjxdoor import benchmark
  cfg, bench = load(name, sets)
  run_dir = pathlib.Path(out or f"runs/{cfg.name}")
  ckpt = run_dir / "checkpoints"
  if ckpt.exists() and any(ckpt.iterdir()):
    raise ValueError(f"{run_dir} already holds a run; choose another --out")
  run_dir.mkdir(parents=True, exist_ok=True)
  (run_dir / "benchmark.toml").write_text(bconfig.dumps(bench), encoding="utf-8")
  record = {"experiment": str(experiment.resolve_path(name)), "sets": list(sets),
            "command": command, "stages": {}}
  t = time.perf_counter()
  trained = runner.train(cfg, run_dir, progress=progress)
  record["stages"]["train_s"] = time.perf_counter() - t
  record["train"] = {k: trained[k] for k in ("env_steps", "grad_steps", "finished")}
  if not trained["finished"]:
    raise ValueError(f"training in {run_dir} stopped before its end; nothing exported")
  policy = trained["policy"]  # a finished run of a door environment writes RUN_DIR/policy.npz
  t = time.perf_counter()
  result = benchmark.run(bench.replace(policy=str(policy)), run_dir, progress=progress,
                         command=command)
  record["stages"]["benchmark_s"] = time.perf_counter() - t
  rates: dict[str, list[float]] = {}
  for c in result["cells"]:
    rates.setdefault(f"{c['controller']}/{c['opening']}", []).append(c["success_rate"])
  record["grid_success"] = {k: sum(v) / len(v) for k, v in rates.items()}
  (run_dir / "run.json").write_text(json.dumps(record, indent=1), encoding="utf-8")
  return {"run_dir": run_dir, "record": record, "benchmark": result, "train": trained}


def add_command(sub) -> None:
  """The ``run`` subcommand (registered by ``mjxdoor.cli``)."""
  rn = sub.add_parser("run", help="train → export → benchmark one experiment in one directory")
  rn.add_argument("experiment", help="a file in experiments/ (name or path)")
  rn.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="override a value: train.num_envs=64, benchmark.episodes=2 (repeatable)")
  rn.add_argument("--out", help="run directory (default runs/<experiment name>)")
  rn.add_argument("--quiet", action="store_true")
  rn.set_defaults(func=_run)


def _run(args) -> int:
  out = run(args.experiment, args.set, args.out, progress=not args.quiet,
            command=command_line(args, ("experiment",)))
  from mjxdoor.benchmark import report
  print(report.markdown(out["benchmark"]))
  stages = ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in out["record"]["stages"].items())
  print(f"run directory {out['run_dir']} ({stages})")
  return 0
