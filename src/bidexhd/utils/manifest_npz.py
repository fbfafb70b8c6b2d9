"""The project's `.npz` convention: a JSON `manifest` (format name and version) beside plain arrays, no pickle."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from bidexhd.utils.npz_problems import unreadable_npz


def load_manifest_npz(path: str | Path, file_format: str, version: int, what: str, how_to_make: str,
                      error: type[Exception] = ValueError) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(manifest, arrays) of a `file_format` v`version` file; one-line errors naming the file ("{path}: no such
    {what} ({how_to_make})", unreadable, wrong format)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise error(f"{path}: no such {what} ({how_to_make})") from None
    except Exception as reason:
        raise error(f"{path}: not a readable {what}: {unreadable_npz(Path(path), reason)}") from None
    try:
        manifest = json.loads(str(arrays.pop("manifest", "{}")))
    except json.JSONDecodeError as reason:
        raise error(f"{path}: field 'manifest': not valid JSON ({reason})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != file_format or manifest.get("version") != version:
        raise error(f"{path}: field 'manifest.format': not a {file_format} v{version} file")
    return manifest, arrays
