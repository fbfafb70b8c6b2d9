"""Typed reads from a task-set file, each failure a TaskSetError naming the file and the field: a damaged or
hand-edited task set fails when it is loaded, not as a KeyError or an IndexError in the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bidexhd.errors import TaskSetError

_JSON_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false", list: "a list",
               dict: "an object"}


class TaskSetFields:
    """The arrays of one task-set file, with typed access to them and to its manifest's JSON fields."""

    def __init__(self, path: Path, arrays: dict[str, np.ndarray]):
        self.path, self.arrays = path, arrays

    def array(self, name: str, shape: tuple[int | None, ...], integer: bool = False) -> np.ndarray:
        """The array `name` of `shape` (None: a dimension of any size), float and finite (or integer)."""
        if name not in self.arrays:
            raise TaskSetError(self.path, name, "array missing")
        value = self.arrays[name]
        if value.ndim != len(shape) or any(e is not None and d != e for d, e in zip(value.shape, shape, strict=True)):
            expected = ", ".join("N" if e is None else str(e) for e in shape)
            raise TaskSetError(self.path, name, f"shape {value.shape}, expected ({expected}{',' * (len(shape) == 1)})")
        if not np.issubdtype(value.dtype, np.integer if integer else np.floating):
            raise TaskSetError(self.path, name, f"dtype {value.dtype}, expected {'integer' if integer else 'float'}")
        if not integer and not np.isfinite(value).all():
            raise TaskSetError(self.path, name, "holds NaN or inf")
        return value

    def value(self, data: Any, name: str, kind: type) -> Any:
        """The JSON value at dotted field `name` (its last part is the key in `data`), of type `kind`; a float
        field accepts an integer, no number field accepts true/false."""
        key = name.rsplit(".", 1)[-1]
        if not isinstance(data, dict) or key not in data:
            raise TaskSetError(self.path, name, "missing")
        found = data[key]
        accepted = (int, float) if kind is float else kind
        if not isinstance(found, accepted) or (kind in (int, float) and isinstance(found, bool)):
            raise TaskSetError(self.path, name, f"{found!r} is not {_JSON_NAMES[kind]}")
        return found

    def triple(self, data: Any, name: str) -> tuple[str, str, str]:
        found = self.value(data, name, list)
        if len(found) != 3 or not all(isinstance(v, str) for v in found):
            raise TaskSetError(self.path, name, f"{found!r} is not [verb, tool, object]")
        return found[0], found[1], found[2]
