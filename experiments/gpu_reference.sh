#!/usr/bin/env bash
# The GPU measurements of issues 2 and 3, in one go (one H100/H200). Usage:
#   bash experiments/gpu_reference.sh OUT_DIR [throughput|ours|brax|all|any|specialists] [BUDGET_S]
# throughput: env steps/s at 1,024-32,768 worlds; ours: train paper_push_ccw until the grid's
# mean success reaches 0.95 (at most BUDGET_S of wall clock); brax: brax's own SAC on the same
# env for BUDGET_S, plotted against ours (OURS=DIR names our run if not OUT_DIR/ours);
# any: the told-ψ generalist (door_any_signs) until every type reaches 0.95 (at most BUDGET_S;
# resumes OUT_DIR/any if there, so a budget longer than one call is reached over several);
# specialists: one single-type run per opening type, BUDGET_S/4 each (issue 7's comparison);
# specialists_shared: the four at once, sharing the GPU for BUDGET_S of wall clock (the same
# total GPU time as one run of BUDGET_S, without four compilations eating a quarter each;
# SPEC_STOP: each ends once every cell of its grid reaches it; SPEC_EVAL: steps between grids);
# onboard: the generalist for the onboard pipeline (EXPERIMENT, default door_any_onboard;
# door_any_all_handles for every handle type) for BUDGET_S; resumes OUT_DIR/onboard if there
# (its checkpoint holds no replay buffer, so it travels between machines);
# hand_ab: the all-handles onboard generalist trained fresh twice at once, sharing the GPU for
# BUDGET_S each: joint-space actions (door_any_all_handles) and hand-space ones
# (door_any_hand), the policies and grids under OUT_DIR/<experiment>; handover_ab: the same
# for door_any_hand and door_any_handover (pull episodes ending at APF's hand-over); AB:
# any two (or more) experiment names instead;
# spec_then_any: issue 7's table in one call: the told-psi generalist alone until every
# type reaches 0.95 (at most ANY_S), then the four specialists sharing the GPU (as
# specialists_shared with SPEC_STOP=0.95) for BUDGET_S;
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
  python3 -m mjxdoor.cli train paper_push_ccw --out "$out/ours" --quiet \
    --set train.max_wall_s="$budget" --set train.total_env_steps=50000000 \
    --set train.eval_every=51200 --set train.stop_at_success=0.95 --set train.checkpoint_every=0
  cp "$out/ours/metrics.csv" "$out/ours/eval.csv" "$out/ours/curves.png" "$out/" 2>/dev/null
fi
if [[ $what == brax || $what == all ]]; then
  python3 -m mjxdoor.cli compare-brax --env door_push_ccw --budget-s "$budget" \
    --out "$out/brax" --ours "${OURS:-$out/ours}"
  cp "$out/brax/brax_sac_curve.json" "$out/brax/comparison.png" "$out/" 2>/dev/null
fi
if [[ $what == any ]]; then
  if [[ -f "$out/any/config.toml" ]]; then  # a later call: go on from the last checkpoint
    python3 -m mjxdoor.cli train --resume "$out/any" --quiet
  else
    python3 -m mjxdoor.cli train door_any_signs --out "$out/any" --quiet \
      --set train.max_wall_s="$budget" --set train.stop_at_success=0.95 \
      --set train.eval_every=153600 --set train.checkpoint_every=307200 --set train.checkpoint_replay_buffer=false
  fi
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
if [[ $what == onboard ]]; then
  if [[ -f "$out/onboard/config.toml" ]]; then  # a later call: go on from the last checkpoint
    python3 -m mjxdoor.cli train --resume "$out/onboard" --quiet
  else
    python3 -m mjxdoor.cli train "${EXPERIMENT:-door_any_onboard}" --out "$out/onboard" --quiet \
      --set train.max_wall_s="$budget" --set train.checkpoint_every=0 --set train.checkpoint_replay_buffer=false
  fi
fi
if [[ $what == hand_ab || $what == handover_ab ]]; then
  if [[ $what == hand_ab ]]; then pair="door_any_all_handles door_any_hand"
  else pair="door_any_hand door_any_handover"; fi
  for exp in ${AB:-$pair}; do
    XLA_PYTHON_CLIENT_MEM_FRACTION=0.45 python3 -m mjxdoor.cli train "$exp" --out "$out/$exp" --quiet \
      --set train.max_wall_s="$budget" --set train.eval_every=3000000 --set train.checkpoint_every=0 \
      > "$out/$exp.log" 2>&1 &
  done
  wait
  tail -n 4 "$out"/door_*.log
fi
if [[ $what == spec_then_any ]]; then
  bash "$0" "$out" any "${ANY_S:-230}"
  SPEC_STOP=0.95 bash "$0" "$out" specialists_shared "$budget"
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
