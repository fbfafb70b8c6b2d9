"""The identity of a task set's content: the SHA-256 of its manifest (task ids, splits, validity, build config,
assets), the digest the report compares evaluations by (`report/consistency.py`).

The file's own bytes would not do: a rebuild of the same task set writes new zip timestamps. Evaluation results
carry it ("taskset_fingerprint"), so an evaluation on one task set is never silently replaced by one on another.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from bidexhd.errors import TaskSetError
from bidexhd.utils.npz_problems import unreadable_npz


def manifest_digest(manifest: str) -> str:
    return hashlib.sha256(manifest.encode()).hexdigest()


def taskset_fingerprint(path: str | Path) -> str:
    """`manifest_digest` of the task-set file `path` (only the manifest is read)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            manifest = str(data["manifest"])
    except FileNotFoundError:
        raise TaskSetError(path, "<file>", "no such task set (build one with `bidexhd tasks build`)") from None
    except KeyError:
        raise TaskSetError(path, "manifest", "array missing (not a task-set file)") from None
    except Exception as error:
        raise TaskSetError(path, "<file>", unreadable_npz(path, error)) from None
    return manifest_digest(manifest)
