"""Load, validate and save demonstrations in the canonical `.npz` format.

World frame, z up, metres, table top at z = 0, quaternions w-x-y-z. The right hand handles the
tool, the left hand the target object. The full specification is docs/data-format.md.
"""

from __future__ import annotations

import json
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bidexhd.assets.registry import AssetRegistry, default_registry
from bidexhd.errors import DemonstrationError
from bidexhd.utils.cache import atomic_savez
from bidexhd.utils.npz_problems import unreadable_npz

FINGERTIP_NAMES = ("thumb", "index", "middle", "ring")
META_KEYS = ("action", "tool", "object", "tool_mesh", "object_mesh", "fps", "source", "sequence",
             "mirrored", "license")
TEXT_META_KEYS = ("action", "tool", "object", "tool_mesh", "object_mesh", "source", "sequence", "license")
# key -> trailing shape after the frame axis
ARRAY_KEYS: dict[str, tuple[int, ...]] = {
    "tool_pos": (3,),
    "tool_quat": (4,),
    "object_pos": (3,),
    "object_quat": (4,),
    "left_wrist_pos": (3,),
    "left_wrist_quat": (4,),
    "right_wrist_pos": (3,),
    "right_wrist_quat": (4,),
    "left_fingertips": (4, 3),
    "right_fingertips": (4, 3),
}
OPTIONAL_ARRAY_KEYS: dict[str, tuple[int, ...]] = {
    "left_keypoints21": (21, 3),
    "right_keypoints21": (21, 3),
}
QUAT_TOLERANCE = 1e-3
MAX_POSITION = 100.0
"""Metres: any coordinate this large is a unit or corruption error, not a table-top demonstration."""


@dataclass
class Demonstration:
    """One bimanual human demonstration; arrays are (N, ...) float64 in the canonical frame."""

    meta: dict[str, Any]
    tool_pos: np.ndarray
    tool_quat: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    left_wrist_pos: np.ndarray
    left_wrist_quat: np.ndarray
    right_wrist_pos: np.ndarray
    right_wrist_quat: np.ndarray
    left_fingertips: np.ndarray
    right_fingertips: np.ndarray
    left_keypoints21: np.ndarray | None = None
    right_keypoints21: np.ndarray | None = None
    path: str = field(default="<memory>", compare=False)

    @property
    def num_frames(self) -> int:
        return int(self.tool_pos.shape[0])

    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    @property
    def name(self) -> str:
        return str(self.meta["sequence"])

    @property
    def triplet(self) -> tuple[str, str, str]:
        return (str(self.meta["action"]), str(self.meta["tool"]), str(self.meta["object"]))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {key: getattr(self, key) for key in ARRAY_KEYS}
        for key in OPTIONAL_ARRAY_KEYS:
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out

    def validate(self, mesh_resolver: Callable[[str], bool] | None = None) -> None:
        validate_fields(self.path, self.meta, self.arrays(), mesh_resolver)


def _check_meta(path: str | Path, meta: Any) -> None:
    if not isinstance(meta, dict):
        raise DemonstrationError(path, "meta", "must be a JSON object")
    for key in META_KEYS:
        if key not in meta:
            raise DemonstrationError(path, f"meta.{key}", "missing")
    fps = meta["fps"]
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real):
        raise DemonstrationError(path, "meta.fps", f"not a number: {fps!r}")
    if not np.isfinite(fps) or fps <= 0:
        raise DemonstrationError(path, "meta.fps", f"must be positive, got {fps}")
    for key in TEXT_META_KEYS:
        if not isinstance(meta[key], str) or not meta[key]:
            raise DemonstrationError(path, f"meta.{key}", f"must be a non-empty string, got {meta[key]!r}")
    mirrored = meta["mirrored"]
    if (not isinstance(mirrored, dict) or set(mirrored) != {"left", "right"}
            or not all(isinstance(v, bool) for v in mirrored.values())):
        raise DemonstrationError(path, "meta.mirrored", "must map 'left' and 'right' to booleans")


def validate_fields(
    path: str | Path,
    meta: Any,
    arrays: dict[str, np.ndarray],
    mesh_resolver: Callable[[str], bool] | None = None,
) -> None:
    """Raise DemonstrationError for the first problem found; return None when the data is usable."""
    _check_meta(path, meta)
    num_frames: int | None = None
    for key, trailing in {**ARRAY_KEYS, **OPTIONAL_ARRAY_KEYS}.items():
        if key not in arrays:
            if key in ARRAY_KEYS:
                raise DemonstrationError(path, key, "missing")
            continue
        value = arrays[key]
        expected = "(N, " + ", ".join(map(str, trailing)) + ")"
        if value.ndim != 1 + len(trailing) or tuple(value.shape[1:]) != trailing:
            raise DemonstrationError(path, key, f"shape {tuple(value.shape)} is not {expected}")
        if not np.issubdtype(value.dtype, np.floating):
            raise DemonstrationError(path, key, f"dtype {value.dtype} is not floating point")
        if num_frames is None:
            num_frames = value.shape[0]
        elif value.shape[0] != num_frames:
            raise DemonstrationError(path, key, f"has {value.shape[0]} frames, others have {num_frames}")
        bad = ~np.isfinite(value)
        if bad.any():
            frame = int(np.argwhere(bad)[0][0])
            raise DemonstrationError(path, key, f"non-finite value (NaN or inf) at frame {frame}")
        if key.endswith("_quat"):
            norms = np.linalg.norm(value, axis=-1)
            norm_error = np.abs(norms - 1.0)
            if (norm_error > QUAT_TOLERANCE).any():
                frame = int(np.argmax(norm_error))
                raise DemonstrationError(
                    path, key, f"quaternion at frame {frame} has norm {norms[frame]:.4f}, expected 1 ± {QUAT_TOLERANCE}"
                )
        elif (np.abs(value) >= MAX_POSITION).any():
            frame = int(np.argwhere(np.abs(value) >= MAX_POSITION)[0][0])
            raise DemonstrationError(path, key, f"position at frame {frame} is {np.abs(value).max():.3g} m from the "
                                     f"origin; expected less than {MAX_POSITION:g} m")
    if not num_frames:
        raise DemonstrationError(path, "tool_pos", "has no frames")
    if mesh_resolver is not None:
        for key in ("tool_mesh", "object_mesh"):
            if not mesh_resolver(str(meta[key])):
                raise DemonstrationError(path, f"meta.{key}", f"mesh '{meta[key]}' cannot be resolved")


def load_demonstration(path: str | Path, registry: AssetRegistry | None = None,
                       check_meshes: bool = True) -> Demonstration:
    """Load and validate one `.npz`; meshes are checked against `registry` (default registry if None)."""
    path = Path(path)
    mesh_resolver = (registry or default_registry()).can_resolve if check_meshes else None
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise DemonstrationError(path, "<file>", "does not exist") from None
    except Exception as error:  # zip or npy corruption: report, never crash the folder scan
        raise DemonstrationError(path, "<file>", unreadable_npz(path, error)) from None
    if "meta" not in contents:
        raise DemonstrationError(path, "meta", "missing")
    try:
        meta = json.loads(str(contents.pop("meta")))
    except json.JSONDecodeError as error:
        raise DemonstrationError(path, "meta", f"not valid JSON ({error})") from None
    validate_fields(path, meta, contents, mesh_resolver)
    arrays = {key: np.asarray(contents[key], dtype=np.float64) for key in ARRAY_KEYS}
    optional = {key: np.asarray(contents[key], dtype=np.float64)
                for key in OPTIONAL_ARRAY_KEYS if key in contents}
    return Demonstration(meta=meta, path=str(path), **arrays, **optional)


def save_demonstration(demo: Demonstration, path: str | Path, registry: AssetRegistry | None = None) -> Path:
    """Validate, then write atomically (a crash never leaves a half-written file)."""
    demo.validate((registry or default_registry()).can_resolve)
    arrays = {key: value.astype(np.float64) for key, value in demo.arrays().items()}
    return atomic_savez(Path(path), meta=np.array(json.dumps(demo.meta, sort_keys=True)), **arrays)
