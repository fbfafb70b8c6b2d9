#!/bin/bash
# Demonstration-guided teachers benchmark (BENCHMARKS.md, "Residual teachers"): for each group, train an IPPO teacher
# for a fixed CPU budget on one core and evaluate it deterministically (16 episodes per task, every split, ε 0.05 /
# 0.075 / 0.1). Groups run one after the other; start two of these (different groups) to fill two cores. Usage:
#   benchmarks/residual_teachers.sh TASKSET OUT_DIR RESULTS_DIR MODE GROUP [GROUP ...]
# MODE: residual (--env action_mode=residual) or paper (the paper's absolute actions). Env: MINUTES (CPU budget per
# run, default 30), EXTRA (more train-teacher flags, e.g. "--env reference_start_share=0.5"), TAG (run-name suffix).
# The best residual recipe so far (BENCHMARKS.md, session 15): EXTRA="--env reference.grasp_approach=preshape
#   --env reference.grasp_search.enabled=true --env reward.scales.action=2.0 --init-std 0.2 --rollouts 32
#   --checkpoint-interval 25". Session 16's best lvf teacher: --rollouts 64 --checkpoint-interval 12, plus
#   --env object_feedback.gain=0.5 --env object_feedback.integral=0.2.
set -euo pipefail
taskset=$1 out=$2 results=$3 mode=$4
shift 4
minutes=${MINUTES:-30} tag=${TAG:-$mode}
mkdir -p "$out" "$results"
for group in "$@"; do
  name="$(echo "$group" | tr -d '(),' | tr ' ' '_')-$tag"
  flags=()
  [ "$mode" = residual ] && flags+=(--env action_mode=residual)
  # shellcheck disable=SC2086
  .venv/bin/bidexhd train teacher --taskset "$taskset" --group "$group" --algo ippo --num-envs 64 --nthread 1 \
    --torch-threads 1 --iterations 1000000 --checkpoint-interval 100 --net cpu --cpu-budget-minutes "$minutes" \
    "${flags[@]}" ${EXTRA:-} --out "$out/$name" --no-progress > "$out/$name.log" 2>&1
  .venv/bin/bidexhd evaluate --checkpoint "$out/$name" --episodes 16 --nthread 1 --no-progress \
    --out "$results/eval16_$name.json" >> "$out/$name.log" 2>&1
  cp "$out/$name/metrics.csv" "$results/metrics_$name.csv"
done
