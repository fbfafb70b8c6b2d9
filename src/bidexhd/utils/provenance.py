"""Where a result was made: the code's commit, the CPU and the versions of the libraries that shape the numbers.

Results on the same task-set fingerprint have differed between fresh machines (the replay baselines of sessions
16, 18 and 20), and a JSON that only names its task set cannot say why. Every evaluation JSON and every run's
config.json therefore carries this record, so two results can be compared field by field. It reads package
metadata and /proc/cpuinfo only: nothing is imported, and nothing here fails a run (an unknown field is None).
"""

from __future__ import annotations

import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import bidexhd

LIBRARIES = ("mujoco", "mujoco-warp", "numpy", "numba", "torch", "skrl", "mink", "coacd", "trimesh",
             "envpool-assets-mujoco-large")
"""The distributions whose versions are recorded: physics, arithmetic, learning, retargeting, meshes, assets."""


@lru_cache(maxsize=1)
def machine_record() -> dict[str, Any]:
    """{"bidexhd", "commit", "dirty", "python", "platform", "cpu", "cpu_count", "versions": {library: version}}."""
    commit, dirty = _git_state(Path(bidexhd.__file__).resolve().parent)
    return {"bidexhd": bidexhd.__version__, "commit": commit, "dirty": dirty,
            "python": platform.python_version(), "platform": platform.platform(), "cpu": cpu_model(),
            "cpu_count": os.cpu_count(), "versions": {name: _version(name) for name in LIBRARIES}}


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str | None:
    """The CPU's model name with its vector extensions (avx2, avx512f), which change floating-point sums."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return platform.processor() or None
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    fields = {key.strip(): value.strip() for key, value in fields.items()}
    model = fields.get("model name") or platform.processor() or None
    flags = set(fields.get("flags", "").split())
    extensions = [flag for flag in ("avx2", "avx512f") if flag in flags]
    return f"{model} ({', '.join(extensions)})" if model and extensions else model


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _git_state(source: Path) -> tuple[str | None, bool | None]:
    """(HEAD's commit, whether tracked files differ from it) of bidexhd's own checkout; None for an installed
    copy, even one that lies inside some other repository (a virtual environment in a user's project)."""
    try:
        top, commit = subprocess.run(["git", "rev-parse", "--show-toplevel", "HEAD"], cwd=source,
                                     capture_output=True, text=True, timeout=10, check=True).stdout.splitlines()
        if Path(top).resolve() / "src" / "bidexhd" != source:
            return None, None
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=source,
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit or None, bool(status.strip())
