#!/usr/bin/env bash
# Issue 7 on this CPU: the four single-type specialists, each for a quarter of the time the
# told-psi generalist (runs/any_signs_handover) took to reach >= 0.95 on every type (1,285 s),
# with that run's settings otherwise (same SAC, hand-over starts, ajar doors, same grid).
set -u
for opening in push_ccw push_cw pull_ccw pull_cw; do
  mjxdoor train docs/runs/cpu_door_any_signs_handover/config.toml --out runs/spec_cpu_$opening \
    --set experiment.env="\"door_$opening\"" --set experiment.name="\"spec_cpu_$opening\"" \
    --set train.max_wall_s=321 --set train.checkpoint_every=0 > runs/spec_cpu_$opening.log 2>&1
done
