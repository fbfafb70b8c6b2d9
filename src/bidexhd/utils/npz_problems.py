"""Say in words why NumPy could not read an `.npz` file: numpy's own messages describe its internals (a text
file is "pickled data", a cut archive is "File is not a zip file")."""

from __future__ import annotations

import zipfile
from pathlib import Path

_ZIP_MAGIC = b"PK\x03\x04"


def unreadable_npz(path: str | Path, error: BaseException) -> str:
    """One line for the file at `path` that `np.load` (or reading one of its arrays) failed on with `error`."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as os_error:
        return f"cannot be read ({os_error.strerror or os_error})"
    if path.is_dir():
        return "is a directory, not a NumPy .npz archive"
    if size == 0:
        return "empty file (0 bytes), not a NumPy .npz archive"
    if head != _ZIP_MAGIC:
        return f"not a NumPy .npz archive (it starts with {head!r}, not a zip header)"
    if not zipfile.is_zipfile(path):
        return f"truncated or damaged .npz archive ({size} bytes; its zip directory is missing)"
    if "pickle" in str(error):
        return "holds an object (pickled) array, which is never loaded; arrays must be numeric"
    return f"damaged .npz archive ({type(error).__name__}: {error})"
