#!/bin/bash
# Student benchmark (BENCHMARKS.md, "Students"): distil one category's teacher(s) into K = 5 and K = 0 students,
# train the BC baseline, evaluate all of them (and, unless TEACHER_EVAL=0, the teachers). Usage:
#   benchmarks/distil_students.sh TASKSET CATEGORY OUT_DIR TEACHER_RUN [TEACHER_RUN ...]
# Env: ITERATIONS (fixed iterations per training run; unset: run for MINUTES of wall time, stopped by SIGTERM,
# which saves a final checkpoint), MINUTES (default 11), POINTS (cloud size, default 128), ENVS (default 32),
# BC_ITERATIONS (default ITERATIONS), EPISODES (evaluation episodes per task, default 4), TEACHER_EVAL (default 1),
# KS (the students' K values, default "5 0"), BC (1: also the BC baseline, the default; 0: students only).
set -euo pipefail
taskset=$1 category=$2 out=$3
shift 3
minutes=${MINUTES:-11} points=${POINTS:-128} envs=${ENVS:-32} episodes=${EPISODES:-4}
common=(--category "$category" --taskset "$taskset" --num-points "$points" --num-envs "$envs"
        --checkpoint-interval 50 --nthread 1 --torch-threads 1 --no-progress)
train() {  # the iteration budget, or the wall-clock one
  if [ -n "${ITERATIONS:-}" ]; then "$@"; else
    timeout -s TERM $((minutes * 60)) "$@" --iterations 100000 || true  # 124: stopped by timeout, 130: by the signal
  fi
}
iterations=()
[ -n "${ITERATIONS:-}" ] && iterations=(--iterations "$ITERATIONS")
for K in ${KS:-5 0}; do
  train .venv/bin/bidexhd train student "${common[@]}" "${iterations[@]}" --teachers "$@" --k-future $K \
    --out "$out/student-k$K"
done
groups=()
[ "${BC:-1}" = 1 ] && for teacher in "$@"; do  # BC learns the same groups as the students
  groups+=(--group "$(.venv/bin/python -c "import json,sys; print(','.join(json.load(open(sys.argv[1]))['teacher']['group']))" "$teacher/config.json")")
done
[ -n "${ITERATIONS:-}" ] && iterations=(--iterations "${BC_ITERATIONS:-$ITERATIONS}")
[ "${BC:-1}" = 1 ] && train .venv/bin/bidexhd train bc "${common[@]}" "${iterations[@]}" "${groups[@]}" --k-future 5 --out "$out/bc-k5"
if [ "${TEACHER_EVAL:-1}" = 1 ]; then
  for teacher in "$@"; do
    .venv/bin/bidexhd evaluate --checkpoint "$teacher" --episodes "$episodes" --nthread 1 --no-progress \
      --out "$out/eval-teacher-$(basename "$teacher").json"
  done
fi
runs=$(for K in ${KS:-5 0}; do echo student-k$K; done)
[ "${BC:-1}" = 1 ] && runs="$runs bc-k5"
for run in $runs; do
  .venv/bin/bidexhd evaluate --checkpoint "$out/$run" --episodes "$episodes" --nthread 1 --no-progress \
    --out "$out/eval-$run.json"
done
