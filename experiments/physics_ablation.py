"""Throughput of physics settings at one batch size, measured in one process (issue 2).

``python experiments/physics_ablation.py OUT.jsonl [NUM_ENVS]`` runs the shipped physics and
the candidates that pass ``python -m mjxdoor.stability`` (MuJoCo C), one JSON line each.
"""
import json
import sys

from mjxdoor import throughput

VARIANTS = {
    "baseline (dt 0.01 s, 20 substeps, ls 8)": {},
    "ls_iterations 4": {"physics": {"ls_iterations": 4}},
    "dt 0.2/15 s (15 substeps), ls 4": {"physics": {"timestep": 0.2 / 15, "ls_iterations": 4}},
}

if __name__ == "__main__":
  out, n = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 4096
  for name, overrides in VARIANTS.items():
    r = throughput.measure("door_push_ccw", n, 20, chunk=10, progress=False, **overrides)
    print(f"{name}: {r.summary()}", flush=True)
    with open(out, "a", encoding="utf-8") as f:
      f.write(json.dumps({"variant": name, **json.loads(throughput.to_json(r))}) + "\n")
