"""Where an evaluation JSON goes and when it may replace one that is there.

An evaluation is written to a temporary file and renamed over the target, so a crash never leaves half a JSON.
A file already there is replaced only by an evaluation on the same task set: the same "taskset_fingerprint"
(`tasks/fingerprint.py`), or, for files written before results carried one, the same task-set path and, once the
new result is known, the same task ids. Anything else (another task set, a file that is not an evaluation)
is refused unless the caller passes `overwrite` (`evaluate --overwrite`), since it may be the only copy of a
result that took hours.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from bidexhd.utils.provenance import machine_record

EVALUATION_FILE = "evaluation.json"


class EvaluationConflict(ValueError):
    """The target holds an evaluation on another task set (or is no evaluation at all)."""


def run_directory(checkpoint: str | Path) -> Path:
    """RUN_DIR of RUN_DIR/checkpoints/iter_*.pt; a checkpoint elsewhere: its own folder."""
    checkpoint = Path(checkpoint)
    return checkpoint.parent.parent if checkpoint.parent.name == "checkpoints" else checkpoint.parent


def check_replaceable(out: Path, taskset: str | Path, fingerprint: str, *, task_ids: list[str] | None = None,
                      overwrite: bool = False) -> None:
    """EvaluationConflict unless `out` is absent, `overwrite` is set, or `out` evaluated the same task set."""
    if overwrite or not out.exists():
        return
    remedy = "pass --overwrite to replace it, or choose another --out"
    try:
        existing = json.loads(out.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise EvaluationConflict(f"{out}: exists and is not an evaluation JSON ({error}); {remedy}") from None
    if not isinstance(existing, dict) or "splits" not in existing:
        raise EvaluationConflict(f"{out}: exists and is not an evaluation JSON (no field 'splits'); {remedy}")
    theirs = existing.get("taskset_fingerprint")
    if theirs is not None:
        same = theirs == fingerprint
    else:
        same = _same_path(existing.get("taskset"), taskset) and (
            task_ids is None or sorted(task_ids) == sorted(evaluated_task_ids(existing)))
    if not same:
        raise EvaluationConflict(f"{out}: holds an evaluation on task set {existing.get('taskset')}, not on "
                                 f"{taskset} (another task set); {remedy}")


def write_evaluation(out: Path, result: dict[str, Any], *, overwrite: bool = False) -> Path:
    """Write `result` to `out` atomically, after `check_replaceable` (now with the result's task ids), with
    the "machine" it ran on (`provenance.machine_record`) unless the result carries one."""
    result = {**result, "machine": result.get("machine") or machine_record()}
    check_replaceable(out, result["taskset"], result["taskset_fingerprint"], task_ids=evaluated_task_ids(result),
                      overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    os.replace(tmp, out)
    return out


def evaluated_task_ids(result: dict[str, Any]) -> list[str]:
    return [task["task_id"] for entry in result["splits"].values() for task in entry.get("tasks", [])]


def _same_path(a: str | Path | None, b: str | Path) -> bool:
    return a is not None and Path(a).resolve() == Path(b).resolve()
