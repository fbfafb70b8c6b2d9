"""Check an output folder before a long command starts writing into it."""

from __future__ import annotations

from pathlib import Path

from bidexhd.errors import RunDirError


def writable_folder(path: str | Path, option: str = "--out") -> Path:
    """`path` if it is, or can become, a folder: neither it nor a parent of it is a file."""
    path = Path(path)
    for folder in (path, *path.parents):
        if folder.exists() and not folder.is_dir():
            where = "is a file" if folder == path else f"is under {folder}, which is a file"
            raise RunDirError(path, option, f"{where}, not a folder")
    return path
