"""A content hash of a task-set file: two files with the same tasks, splits and assets hash the same.

The file's own bytes would not do: a rebuild of the same task set writes new zip timestamps. The hash covers
every array of the file (the manifest of task scalars and splits is one) by name, dtype, shape and data.
Evaluation results carry it ("taskset_fingerprint"), so an evaluation on one task set is never silently
replaced by one on another.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from bidexhd.tasks.taskset import TaskSetError


def taskset_fingerprint(path: str | Path) -> str:
    """'sha256:<hex>' of the arrays of the task-set file `path`."""
    digest = hashlib.sha256()
    try:
        with np.load(path, allow_pickle=False) as data:
            for name in sorted(data.files):
                array = np.ascontiguousarray(data[name])
                digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
                digest.update(array.tobytes())
    except FileNotFoundError:
        raise TaskSetError(f"{path}: no such task set (build one with `bidexhd tasks build`)") from None
    except Exception as error:
        raise TaskSetError(f"{path}: not a readable task set ({error})") from None
    return f"sha256:{digest.hexdigest()}"
