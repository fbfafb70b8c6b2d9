"""The canonical bimanual demonstration: one `.npz` per demonstration (see docs/data-format.md)."""

from bidexhd.demonstrations.folder import FolderReport, load_folder
from bidexhd.demonstrations.format import (
    ARRAY_KEYS,
    FINGERTIP_NAMES,
    META_KEYS,
    Demonstration,
    DemonstrationError,
    load_demonstration,
    save_demonstration,
)

__all__ = [
    "ARRAY_KEYS",
    "FINGERTIP_NAMES",
    "META_KEYS",
    "Demonstration",
    "DemonstrationError",
    "FolderReport",
    "load_demonstration",
    "load_folder",
    "save_demonstration",
]
