#!/usr/bin/env bash
# GPU check of the MuJoCo Warp backend on a machine with an NVIDIA GPU: env steps/s of
# `bidexhd bench env --backend warp` at 1,024 / 4,096 / 16,384 envs, then a short IPPO teacher run on the
# Warp backend, and a summary of env steps/s and learning fps (env steps per second of training wall time).
# Target on one H100: >= 200,000 env steps/s at 4,096+ envs for the default task suite's scene.
#
# Usage: scripts/gpu_check.sh [TASKSET]     (default tasks/grab_default.npz, built from the GRAB wheel if missing)
# Environment: PYTHON (python3), OUT_DIR (runs/gpu_check), ITERATIONS (20), TRAIN_ENVS (4096), STEPS (50).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TASKSET="${1:-tasks/grab_default.npz}"
OUT_DIR="${OUT_DIR:-runs/gpu_check}"
ITERATIONS="${ITERATIONS:-20}"
TRAIN_ENVS="${TRAIN_ENVS:-4096}"
STEPS="${STEPS:-50}"

if ! nvidia-smi; then
  echo "gpu_check: nvidia-smi failed: this machine has no usable NVIDIA GPU or driver" >&2
  exit 1
fi

# Environment: .venv with a CUDA torch and the warp extra (mujoco-warp, warp-lang), installed only if missing.
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
if ! .venv/bin/python -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)" 2>/dev/null; then
  # PyPI's Linux x86-64 torch wheels are CUDA builds; --force-reinstall replaces a '+cpu' build of the same version
  .venv/bin/pip install --quiet --force-reinstall "torch==2.13.0"
fi
if ! .venv/bin/python -c "import bidexhd, mujoco_warp" 2>/dev/null; then
  .venv/bin/pip install --quiet -e ".[warp]"
fi
.venv/bin/python - <<'PY'
import torch
import warp as wp

wp.init()
assert torch.cuda.is_available(), "torch does not see the GPU"
print(f"torch {torch.__version__} on {torch.cuda.get_device_name()}; warp {wp.__version__}, devices "
      f"{[str(d) for d in wp.get_cuda_devices()]}")
PY

[ -f "$TASKSET" ] || .venv/bin/bidexhd tasks build --out "$TASKSET"
mkdir -p "$OUT_DIR"
BENCH="$OUT_DIR/bench_env_warp.json"
RUN="$OUT_DIR/teacher_ippo_warp_$(date +%Y%m%d-%H%M%S)"

echo "== bench env --backend warp (all tasks of $TASKSET in one batched model)"
.venv/bin/bidexhd bench env --backend warp --device cuda --taskset "$TASKSET" --num-envs 1024 4096 16384 \
  --steps "$STEPS" --repeats 3 --json | tee "$BENCH"

echo "== train teacher --backend warp (IPPO, $TRAIN_ENVS envs, $ITERATIONS iterations)"
.venv/bin/bidexhd train teacher --backend warp --device cuda --taskset "$TASKSET" --group "(pour, vessel, vessel)" \
  --algo ippo --num-envs "$TRAIN_ENVS" --iterations "$ITERATIONS" --checkpoint-interval 0 --out "$RUN" --no-progress

echo "== summary"
.venv/bin/python - "$BENCH" "$RUN/metrics.csv" <<'PY'
import csv
import json
import statistics
import sys

bench = json.load(open(sys.argv[1]))
for row in bench["results"]:
    print(f"env steps/s  {row['num_envs']:>6} envs: {row['env_steps_per_s']:>12,.0f}   "
          f"(bare physics {row['raw_steps_per_s']:,.0f})")
rows = list(csv.DictReader(open(sys.argv[2])))
steady = rows[1:] or rows  # the first iteration includes Warp's kernel compilation and CUDA-graph capture
print(f"learning fps (median over {len(steady)} iterations, the first left out): "
      f"{statistics.median(float(r['fps']) for r in steady):,.0f} env steps/s of training; "
      f"stepping alone {statistics.median(float(r['env_fps']) for r in steady):,.0f}")
PY
