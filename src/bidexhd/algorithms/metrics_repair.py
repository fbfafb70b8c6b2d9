"""metrics.csv as a resumed run finds it: cut back to the checkpoint it resumes from, torn lines dropped.

A run that crashed after its last checkpoint leaves rows past it (they are written again by the resumed run), and a
power cut can leave a torn last line or a tail of NUL bytes (the file's size reached the disk, its data did not).
A line is kept only if it is whole: it ends with a line break, has no NUL, has one field per header column, and
each field is a number or empty (a NaN metric). Of the whole rows those up to the resume iteration are kept,
once each (the last one written), in order. The file is replaced atomically, so a crash during the repair leaves
the old file.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path


def repair_metrics(path: Path, columns: Sequence[str], resume_iteration: int) -> int:
    """Rewrite `path` with `columns` and its whole rows up to `resume_iteration`; how many lines it dropped."""
    lines = path.read_bytes().splitlines(keepends=True)
    header = next(csv.reader([lines[0].decode("utf-8", "replace")])) if lines and _whole(lines[0]) else []
    by_iteration: dict[int, dict[str, str]] = {}
    dropped = 0
    for line in lines[1:]:
        row = _parse(line, header)
        if row is None:
            dropped += 1
        elif int(row["iteration"]) <= resume_iteration:
            by_iteration[int(row["iteration"])] = row
        else:
            dropped += 1
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, columns, restval="", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(by_iteration[i] for i in sorted(by_iteration))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text.getvalue(), newline="")
    os.replace(tmp, path)
    return dropped


def _whole(line: bytes) -> bool:
    return line.endswith(b"\n") and b"\0" not in line


def _parse(line: bytes, header: list[str]) -> dict[str, str] | None:
    if not header or not _whole(line):
        return None
    try:
        fields = next(csv.reader([line.decode("utf-8")]))
    except (UnicodeDecodeError, StopIteration, csv.Error):
        return None
    if len(fields) != len(header) or not all(_number_or_empty(f) for f in fields):
        return None
    row = dict(zip(header, fields, strict=True))
    return row if row.get("iteration", "").isdigit() else None


def _number_or_empty(field: str) -> bool:
    if not field:
        return True
    try:
        float(field)
    except ValueError:
        return False
    return True
