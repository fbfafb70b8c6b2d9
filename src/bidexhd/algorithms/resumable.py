"""The one rule for what `--resume` may change, for every kind of run (teacher, student, BC).

A resumed run continues the run its checkpoint holds, so every config field but these must be the checkpoint's:
a run may be extended (in iterations or CPU time) and checkpoint more or less often. The CLI's `--resume` takes
exactly these from the command line. Kept free of heavy imports: the CLI reads it to word its `--help`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

RESUMABLE_CHANGES = ("iterations", "checkpoint_interval", "cpu_budget_minutes")


def resumable(changes: Mapping[str, Any]) -> dict[str, Any]:
    """The `changes` a resume may apply (None: keep the checkpoint's value)."""
    return {k: v for k, v in changes.items() if v is not None and k in RESUMABLE_CHANGES}


def changed_fields(ours: Mapping[str, Any], theirs: Mapping[str, Any]) -> list[str]:
    """The fields of `ours` other than RESUMABLE_CHANGES whose values differ from the checkpoint's `theirs`."""
    return [k for k in ours if k not in RESUMABLE_CHANGES and _plain(ours[k]) != _plain(theirs.get(k))]


def _plain(value: Any) -> Any:
    """JSON's view of a value (tuples and lists compare equal after a checkpoint round trip)."""
    return json.loads(json.dumps(value, default=list))
