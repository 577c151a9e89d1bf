#!/usr/bin/env bash
# The GPU measurements of issues 2 and 3, in one go (one H100/H200). Usage:
#   bash experiments/gpu_reference.sh OUT_DIR [throughput|ours|brax|all] [BUDGET_S]
# throughput: env steps/s at 1,024-32,768 worlds; ours: train paper_push_ccw for BUDGET_S of
# wall clock; brax: brax's own SAC on the same env for the same budget, plotted against ours.
set -uo pipefail
out=${1:?output directory}; what=${2:-all}; budget=${3:-300}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/gpu.txt"
git log --oneline -1 2>/dev/null | tee "$out/commit.txt"
if [[ $what == throughput || $what == all ]]; then
  python3 -m mjxdoor.cli throughput --env door_push_ccw --num-envs 1024 4096 16384 32768 \
    --steps 40 --chunk 10 --quiet --json "$out/throughput.jsonl"
fi
if [[ $what == ours || $what == all ]]; then
  python3 -m mjxdoor.cli train paper_push_ccw --out "$out/ours" --quiet \
    --set train.max_wall_s="$budget" --set train.total_env_steps=50000000 \
    --set train.eval_every=250000 --set train.checkpoint_every=0
  cp "$out/ours/metrics.csv" "$out/ours/eval.csv" "$out/ours/curves.png" "$out/" 2>/dev/null
fi
if [[ $what == brax || $what == all ]]; then
  python3 -m mjxdoor.cli compare-brax --env door_push_ccw --budget-s "$budget" \
    --out "$out/brax" --ours "$out/ours"
  cp "$out/brax/brax_sac_curve.json" "$out/brax/comparison.png" "$out/" 2>/dev/null
fi
