#!/usr/bin/env bash
# One-command setup: creates .venv and installs bidexhd with everything the tests need.
# Torch: if no torch is installed in .venv yet, take the CPU wheel torch==2.13.0 (GPU users: install
# your CUDA build of torch into .venv first, then run this script; it will keep it).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
if ! .venv/bin/python -c "import torch" >/dev/null 2>&1; then
  .venv/bin/pip install --quiet "torch==2.13.0"
fi
.venv/bin/pip install --quiet -e ".[dev]"
.venv/bin/bidexhd --version
echo "bidexhd is set up in .venv (activate with: source .venv/bin/activate)"
