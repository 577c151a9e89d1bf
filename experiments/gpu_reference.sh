#!/usr/bin/env bash
# The GPU measurements of issues 2 and 3, in one go (one H100/H200). Usage:
#   bash experiments/gpu_reference.sh OUT_DIR [throughput|ours|brax|all|specialists|generalist|seg] [BUDGET_S]
# throughput: env steps/s at 1,024-32,768 worlds; ours: train paper_push_ccw until the grid's
# mean success reaches 0.95 (at most BUDGET_S of wall clock); brax: brax's own SAC on the same
# env for BUDGET_S, plotted against ours (OURS=DIR names our run if not OUT_DIR/ours);
# specialists: one single-type run per opening type, BUDGET_S/4 each (issue 7's comparison);
# specialists_shared: the four at once, sharing the GPU for BUDGET_S of wall clock (the same
# total GPU time as one run of BUDGET_S, without four compilations eating a quarter each;
# SPEC_STOP: each ends once every cell of its grid reaches it; SPEC_EVAL: steps between grids);
# generalist: the real-door generalist (door_any_real, issue 34) for BUDGET_S; resumes
# OUT_DIR/generalist if there (its checkpoint holds no replay buffer, so it travels between
# machines and a budget longer than one call is reached over several);
# scale: SAC at scale (issue 33): paper_push_ccw, then scale_push_ccw, each from its own empty
# compilation cache until the grid's mean success reaches 0.95 or BUDGET_S of wall clock;
# the two time-to-target numbers of one machine, compilation included (ours and scale take
# TRAIN_SETS, more `--set` words for every run, e.g. TRAIN_SETS='--set env.physics.impl="warp"');
# seg: the handle segmentation (issue 9) on the GPU: renders the 9,600 + 480 views with every
# core (MUJOCO_GL=egl), then trains two models at once for BUDGET_S each: the shipped
# architecture from the shipped weights, and a wider one from scratch, both on batches of 64,
# their cosine schedules ending with the time budget (the step counts are never reached)
# (SEG_MEM: each one's share of GPU memory, so that an RL run can share the GPU).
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
  # shellcheck disable=SC2086  (TRAIN_SETS is split into words on purpose)
  python3 -m mjxdoor.cli train paper_push_ccw --out "$out/ours" --quiet \
    --set train.max_wall_s="$budget" --set train.total_env_steps=50000000 \
    --set train.eval_every=51200 --set train.stop_at_success=0.95 --set train.checkpoint_every=0 \
    ${TRAIN_SETS:-}
  cp "$out/ours/metrics.csv" "$out/ours/eval.csv" "$out/ours/curves.png" "$out/" 2>/dev/null
fi
if [[ $what == brax || $what == all ]]; then
  python3 -m mjxdoor.cli compare-brax --env door_push_ccw --budget-s "$budget" \
    --out "$out/brax" --ours "${OURS:-$out/ours}"
  cp "$out/brax/brax_sac_curve.json" "$out/brax/comparison.png" "$out/" 2>/dev/null
fi
if [[ $what == specialists ]]; then
  for opening in push_ccw push_cw pull_ccw pull_cw; do
    python3 -m mjxdoor.cli train paper_push_ccw --out "$out/spec_$opening" --quiet \
      --set experiment.env="\"door_$opening\"" --set experiment.name="\"spec_$opening\"" \
      --set train.max_wall_s=$((budget / 4)) --set train.checkpoint_every=0
  done
fi
if [[ $what == specialists_shared ]]; then
  for opening in push_ccw push_cw pull_ccw pull_cw; do
    XLA_PYTHON_CLIENT_MEM_FRACTION=0.2 python3 -m mjxdoor.cli train paper_push_ccw \
      --out "$out/spec_$opening" --quiet \
      --set experiment.env="\"door_$opening\"" --set experiment.name="\"spec_$opening\"" \
      --set train.max_wall_s="$budget" --set train.checkpoint_every=0 \
      --set train.eval_every="${SPEC_EVAL:-153600}" --set train.stop_at_success="${SPEC_STOP:-0}" \
      > "$out/spec_$opening.log" 2>&1 &
  done
  wait
  tail -n 3 "$out"/spec_*.log
fi
if [[ $what == generalist ]]; then
  if [[ -f "$out/generalist/config.toml" ]]; then  # a later call: go on from the last checkpoint
    sed -i "s/^max_wall_s = .*/max_wall_s = $budget/" "$out/generalist/config.toml"
    python3 -m mjxdoor.cli train --resume "$out/generalist" --quiet
  else
    python3 -m mjxdoor.cli train door_any_real --out "$out/generalist" --quiet \
      --set train.max_wall_s="$budget" --set train.checkpoint_replay_buffer=false --set train.max_checkpoints=1
  fi
fi
if [[ $what == scale ]]; then
  for name in paper_push_ccw scale_push_ccw; do
    JAX_COMPILATION_CACHE_DIR="$out/cache_$name" \
      python3 -m mjxdoor.cli train "$name" --out "$out/$name" --quiet \
      --set train.max_wall_s="$budget" --set train.total_env_steps=50000000 \
      --set train.eval_every=204800 --set train.stop_at_success=0.95 \
      --set train.checkpoint_every=0 --set train.checkpoint_replay_buffer=false ${TRAIN_SETS:-}
    rm -rf "$out/cache_$name"
  done
fi
if [[ $what == seg ]]; then
  cache=${SEG_CACHE:-/tmp/seg_cache}
  MUJOCO_GL=egl python3 -c "
from mjxdoor.seg import dataset as d
d.load_split(d.TRAIN, ${SEG_VIEWS:-9600}, 0, '$cache', print, $(nproc))
d.load_split(d.HELDOUT, ${SEG_HELDOUT:-480}, d.HELDOUT_SEED_OFFSET, '$cache', print, $(nproc))"
  # SEG_END_S: end training this many seconds after the script started, however long the
  # rendering took (instead of BUDGET_S), so that the whole run fits one device call.
  [[ -n ${SEG_END_S:-} ]] && budget=$(( SEG_END_S - SECONDS )) && echo "seg training budget: $budget s"
  common=(--set data.train_images=${SEG_VIEWS:-9600} --set data.heldout_images=${SEG_HELDOUT:-480} --set "data.cache_dir=\"$cache\"" --set train.batch_size=64
          --set train.eval_every=2000 --set train.checkpoint_every=4000 --set train.time_budget_s="$budget")
  XLA_PYTHON_CLIENT_MEM_FRACTION=${SEG_MEM:-0.4} python3 -m mjxdoor.cli train-seg seg_handles --out "$out/seg_ft" "${common[@]}" \
    --set train.init_from=\"artifacts/handle_seg.npz\" --set train.steps=200000 --set train.learning_rate=1e-3 \
    --set train.warmup_steps=200 > "$out/seg_ft.log" 2>&1 &
  XLA_PYTHON_CLIENT_MEM_FRACTION=${SEG_MEM:-0.4} python3 -m mjxdoor.cli train-seg seg_handles --out "$out/seg_wide" "${common[@]}" \
    --set model.width1=32 --set model.width2=64 --set model.width3=96 --set model.fuse_width=48 \
    --set train.steps=200000 > "$out/seg_wide.log" 2>&1 &
  wait
  tail -n 2 "$out"/seg_*.log
fi
