"""Read a checkpoint file safely (`weights_only=True`) and say in one line why one cannot be used: torch's own
errors name zip internals ("PytorchStreamReader failed reading zip archive") or print a page of advice."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from bidexhd.errors import CheckpointError

FORMAT = "bidexhd-teacher"
VERSION = 1
_FIELDS = {"config": dict, "iteration": int, "env_steps": int, "modules": dict}
"""Fields every checkpoint (teacher, student, BC) carries, with their types."""


def read_checkpoint_file(path: Path) -> Any:
    if path.is_dir():
        raise CheckpointError(path, "<file>", "is a directory without checkpoints/iter_*.pt")
    size = path.stat().st_size
    if size == 0:
        raise CheckpointError(path, "<file>", "empty file (0 bytes)")
    with path.open("rb") as f:
        if f.read(4) != b"PK\x03\x04":
            raise CheckpointError(path, "<file>", "not a PyTorch checkpoint (no zip archive)")
    damaged = _damaged_member(path)
    if damaged:
        raise CheckpointError(path, "<file>", f"truncated or damaged ({size} bytes): {damaged}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:  # weights_only refused a global: nothing of it ran
        first = str(error).split("\n", 2)
        detail = next((line for line in first if "Unsupported global" in line), first[0])
        raise CheckpointError(path, "<file>", f"refused by the safe loader ({detail.strip()[:200]})") from None
    except Exception as error:  # damaged zip members, bad tensor records, ...
        problem = str(error).splitlines()[0][:200] if str(error) else ""
        raise CheckpointError(path, "<file>", f"damaged checkpoint ({type(error).__name__}: {problem})") from None


def _damaged_member(path: Path) -> str | None:
    """Torch reads a zip without checking its CRCs, so a flipped byte in a tensor loads as a wrong weight; the
    zip's own CRC-32 of every member catches it."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except Exception as error:  # zipfile raises BadZipFile, EOFError, ValueError, UnicodeDecodeError, ...
        return f"unreadable zip archive ({type(error).__name__}: {error})"
    return f"member '{bad}' fails its CRC-32 check" if bad is not None else None


def checked_payload(path: Path, payload: Any) -> dict[str, Any]:
    """`payload` if it is a bidexhd checkpoint with the common fields of the right types."""
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("version") != VERSION:
        raise CheckpointError(path, "format", f"not a {FORMAT} v{VERSION} checkpoint")
    for key, kind in _FIELDS.items():
        if key not in payload:
            raise CheckpointError(path, key, "missing")
        if not isinstance(payload[key], kind) or isinstance(payload[key], bool):
            raise CheckpointError(path, key, f"{type(payload[key]).__name__}, expected {kind.__name__}")
    return payload
