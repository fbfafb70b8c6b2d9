#!/bin/bash
# Student benchmark (BENCHMARKS.md, "Students"): distil one category's teacher(s) into K = 5 and K = 0 students,
# train the BC baseline, evaluate all of them next to the teacher. Each training run gets a fixed wall time and is
# stopped by SIGTERM (which saves a final checkpoint). Usage:
#   benchmarks/distil_students.sh TASKSET CATEGORY OUT_DIR TEACHER_RUN [TEACHER_RUN ...]
# Env: MINUTES (wall time per training run, default 11), POINTS (cloud size, default 128), ENVS (default 32).
set -euo pipefail
taskset=$1 category=$2 out=$3
shift 3
minutes=${MINUTES:-11} points=${POINTS:-128} envs=${ENVS:-32}
common=(--category "$category" --taskset "$taskset" --num-points "$points" --num-envs "$envs" --iterations 100000
        --checkpoint-interval 50 --nthread 1 --torch-threads 1 --no-progress)
for K in 5 0; do
  timeout -s TERM $((minutes * 60)) .venv/bin/bidexhd train student "${common[@]}" --teachers "$@" --k-future $K \
    --out "$out/student-k$K" || true  # 124: stopped by timeout, 130: by the signal
done
groups=()
for teacher in "$@"; do  # BC learns the same groups as the students
  groups+=(--group "$(.venv/bin/python -c "import json,sys; print(','.join(json.load(open(sys.argv[1]))['teacher']['group']))" "$teacher/config.json")")
done
timeout -s TERM $((minutes * 60)) .venv/bin/bidexhd train bc "${common[@]}" "${groups[@]}" --k-future 5 \
  --out "$out/bc-k5" || true
for teacher in "$@"; do
  .venv/bin/bidexhd evaluate --checkpoint "$teacher" --episodes 4 --nthread 1 --out "$out/eval-teacher-$(basename "$teacher").json"
done
for run in student-k5 student-k0 bc-k5; do
  .venv/bin/bidexhd evaluate --checkpoint "$out/$run" --episodes 4 --nthread 1 --out "$out/eval-$run.json"
done
