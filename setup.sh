#!/usr/bin/env bash
# One-command setup: creates .venv and installs bidexhd with everything the tests need.
# Torch: if no torch is installed in .venv yet, take the CPU wheel torch==2.13.0 (GPU users: install
# your CUDA build of torch into .venv first, then run this script; it will keep it).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON="${PYTHON:-python3}"

# Offscreen rendering (MuJoCo through EGL with Mesa's software renderer) needs these Debian packages;
# headless Chromium (with a font) is what tests/test_report_html.py checks the HTML report in.
DEB_PACKAGES="libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri libgbm1 chromium fonts-dejavu-core"
installed=$(dpkg-query -W -f='${Status}\n' $DEB_PACKAGES 2>/dev/null | grep -c '^install ok installed' || true)
if [ "$installed" -lt "$(echo $DEB_PACKAGES | wc -w)" ]; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $DEB_PACKAGES >/dev/null
  else
    echo "note: rendering and the HTML report test need: sudo apt-get install $DEB_PACKAGES" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
if ! .venv/bin/python -c "import torch" >/dev/null 2>&1; then
  .venv/bin/pip install --quiet "torch==2.13.0"
fi
.venv/bin/pip install --quiet -e ".[dev]"
.venv/bin/bidexhd --version
echo "bidexhd is set up in .venv (activate with: source .venv/bin/activate)"
