"""Read TACO V1 sequences (docs: /work/shared/notes/taco-format.md) as canonical demonstrations.

TACO's world is already z up, in metres, with the origin on the table, so poses are used as they
are. The right hand holds the tool (`tool_<id>.npy`), the left hand the target (`target_<id>.npy`).
Every pickle is read with the restricted unpickler: the files come from a third party.
"""

from __future__ import annotations

import functools
import pickle
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from bidexhd.datasets.mano import ManoHand, find_mano_model
from bidexhd.demonstrations.format import Demonstration, DemonstrationError
from bidexhd.demonstrations.hand_frame import MANO_FINGERTIPS, hand_frame_from_mano_joints
from bidexhd.utils.rotations import matrix_to_quat
from bidexhd.utils.safe_pickle import safe_load

TACO_FPS = 30.0
TACO_LICENSE = "TACO terms (obtain from the authors); MANO licence"
SIDES = ("left", "right")
_TRIPLET = re.compile(r"^\(([^,]+), ([^,]+), ([^,]+)\)$")


def parse_triplet(name: str) -> tuple[str, str, str] | None:
    """'(pour in some, teapot, cup)' -> ('pour in some', 'teapot', 'cup'); None if not a triplet."""
    match = _TRIPLET.match(name)
    if match is None:
        return None
    action, tool, target = (part.strip() for part in match.groups())
    return action, tool, target


def list_taco_sequences(root: str | Path, actions: Iterable[str] | None = None) -> list[tuple[str, str]]:
    """(triplet folder, sequence folder) pairs, sorted, from Hand_Poses and Object_Poses together."""
    root = Path(root)
    if isinstance(actions, str):
        actions = [actions]
    wanted = None if actions is None else set(actions)
    found: set[tuple[str, str]] = set()
    for kind in ("Hand_Poses", "Object_Poses"):
        if not (root / kind).is_dir():
            raise DemonstrationError(root / kind, "<folder>", "does not exist (is this a TACO root?)")
        for triplet in (root / kind).iterdir():
            parsed = parse_triplet(triplet.name)
            if not triplet.is_dir() or parsed is None or (wanted is not None and parsed[0] not in wanted):
                continue
            found.update((triplet.name, seq.name) for seq in triplet.iterdir() if seq.is_dir())
    return sorted(found)


def _array(value: Any, path: Path, field: str, size: int) -> np.ndarray:
    if hasattr(value, "detach"):  # torch tensor
        value = value.detach().cpu().numpy()
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DemonstrationError(path, field, f"not numeric ({type(value).__name__})") from None
    if array.size != size:
        raise DemonstrationError(path, field, f"shape {array.shape} is not ({size},)")
    return array.reshape(size)


def _unpickle(path: Path) -> Any:
    try:
        return safe_load(path)
    except (pickle.UnpicklingError, EOFError, OSError, ValueError, TypeError, AttributeError, ImportError,
            RuntimeError) as error:  # whatever a corrupt file raises; UnsafePickleError included
        raise DemonstrationError(path, "<file>", f"not a readable pickle ({error})") from None


def _read_hand_poses(hand_dir: Path, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 48) axis-angle poses and (N, 3) wrist positions from one pickle or a folder of frames."""
    single, folder = hand_dir / f"{side}_hand.pkl", hand_dir / f"{side}_hand"
    if single.is_file():
        data = _unpickle(single)
        if not isinstance(data, dict) or not data:
            raise DemonstrationError(single, "<file>", "is not a non-empty dict keyed by frame")
        try:
            keys = sorted(data)
        except TypeError:
            raise DemonstrationError(single, "<keys>", "frame keys cannot be sorted") from None
        frames = [(single, f"frame {key!r}: ", data[key]) for key in keys]
    elif folder.is_dir() and any(folder.glob("*.pkl")):
        frames = [(file, "", _unpickle(file)) for file in sorted(folder.glob("*.pkl"))]
    else:
        raise DemonstrationError(single, "<file>", f"does not exist (nor a folder {folder.name}/ of frames)")
    poses, trans = [], []
    for path, prefix, frame in frames:
        if not isinstance(frame, dict):
            raise DemonstrationError(path, prefix.rstrip(": ") or "<file>", "is not a dict")
        for key in ("hand_pose", "hand_trans"):
            if key not in frame:
                raise DemonstrationError(path, prefix + key, "missing")
        poses.append(_array(frame["hand_pose"], path, prefix + "hand_pose", 48))
        trans.append(_array(frame["hand_trans"], path, prefix + "hand_trans", 3))
    return np.stack(poses), np.stack(trans)


def _read_betas(hand_dir: Path, side: str) -> np.ndarray:
    path = hand_dir / f"{side}_hand_shape.pkl"
    if not path.is_file():
        return np.zeros(10)  # as TACO's own loader: no shape file means the mean shape
    data = _unpickle(path)
    if not isinstance(data, dict) or "hand_shape" not in data:
        raise DemonstrationError(path, "hand_shape", "missing")
    return _array(data["hand_shape"], path, "hand_shape", 10)


def _read_object(obj_dir: Path, role: str) -> tuple[str, np.ndarray, Path]:
    """(id, (N, 4, 4) object-to-world poses, file) for role 'tool' or 'target'."""
    files = sorted(obj_dir.glob(f"{role}_*.npy"))
    if len(files) != 1:
        problem = "missing" if not files else f"{len(files)} files, expected one"
        raise DemonstrationError(obj_dir / f"{role}_<id>.npy", "<file>", problem)
    path = files[0]
    try:
        poses = np.load(path, allow_pickle=False).astype(np.float64)
    except (OSError, ValueError) as error:
        raise DemonstrationError(path, "<file>", f"not a readable .npy ({error})") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise DemonstrationError(path, "pose", f"shape {poses.shape} is not (N, 4, 4)")
    bad = ~np.isfinite(poses).all(axis=(1, 2))
    if bad.any():
        raise DemonstrationError(path, "pose", f"non-finite value at frame {int(np.argmax(bad))}")
    # A scale baked into the matrix (e.g. cm) would otherwise be silently dropped by matrix_to_quat.
    rot = poses[:, :3, :3]
    orthonormal_error = np.abs(rot @ rot.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    bad = (orthonormal_error > 1e-3) | (np.linalg.det(rot) < 0)
    if bad.any():
        raise DemonstrationError(path, "pose", f"frame {int(np.argmax(bad))} is not a rotation matrix")
    return path.stem.split("_", 1)[1], poses, path


@functools.lru_cache(maxsize=4)
def _cached_hand(side: str, model_dir: str, mtime_ns: int) -> ManoHand:
    return ManoHand(side, model_dir)


def mano_hand(side: str, mano_dir: str | Path | None = None) -> ManoHand:
    """ManoHand for `side`, built once per model file (building costs about a second)."""
    path = find_mano_model(side, mano_dir)
    return _cached_hand(side, str(path.parent), path.stat().st_mtime_ns)


def read_taco_sequence(root: str | Path, triplet: str, sequence: str,
                       mano_dir: str | Path | None = None) -> Demonstration:
    """One TACO sequence as a validated Demonstration (meshes are not checked here)."""
    root = Path(root)
    hand_dir = root / "Hand_Poses" / triplet / sequence
    obj_dir = root / "Object_Poses" / triplet / sequence
    parsed = parse_triplet(triplet)
    if parsed is None:
        raise DemonstrationError(hand_dir, "triplet", f"'{triplet}' is not '(action, tool, target)'")
    action, tool_name, object_name = parsed
    tool_id, tool_poses, tool_path = _read_object(obj_dir, "tool")
    object_id, object_poses, _ = _read_object(obj_dir, "target")
    num_frames = len(tool_poses)
    if len(object_poses) != num_frames:
        raise DemonstrationError(obj_dir / f"target_{object_id}.npy", "pose",
                                 f"has {len(object_poses)} frames, {tool_path.name} has {num_frames}")
    arrays: dict[str, np.ndarray] = {}
    for side in SIDES:
        poses, trans = _read_hand_poses(hand_dir, side)
        if len(poses) != num_frames:
            raise DemonstrationError(hand_dir / f"{side}_hand.pkl", "hand_pose",
                                     f"has {len(poses)} frames, {tool_path.name} has {num_frames}")
        joints = mano_hand(side, mano_dir).joints21(poses, trans, _read_betas(hand_dir, side))
        arrays[f"{side}_wrist_pos"] = joints[:, 0]
        arrays[f"{side}_wrist_quat"] = hand_frame_from_mano_joints(joints, side)
        arrays[f"{side}_fingertips"] = joints[:, list(MANO_FINGERTIPS)]
        arrays[f"{side}_keypoints21"] = joints
    meta = {
        "action": action, "tool": tool_name, "object": object_name,
        "tool_mesh": f"taco:{tool_id}", "object_mesh": f"taco:{object_id}",
        "fps": TACO_FPS, "source": "taco", "sequence": f"{triplet}/{sequence}",
        "mirrored": {"left": False, "right": False}, "license": TACO_LICENSE,
        "tool_id": tool_id, "object_id": object_id,
    }
    demo = Demonstration(
        meta=meta, path=str(hand_dir),
        tool_pos=tool_poses[:, :3, 3], tool_quat=matrix_to_quat(tool_poses[:, :3, :3]),
        object_pos=object_poses[:, :3, 3], object_quat=matrix_to_quat(object_poses[:, :3, :3]),
        **arrays,
    )
    demo.validate()
    return demo


def read_taco(root: str | Path, actions: Iterable[str] | None = None,
              mano_dir: str | Path | None = None) -> tuple[list[Demonstration], list[DemonstrationError]]:
    """All (or the given actions') sequences; broken ones are reported, not raised."""
    for side in SIDES:  # a missing MANO model is the user's setup, not a broken sequence: fail now
        find_mano_model(side, mano_dir)
    demos, errors = [], []
    for triplet, sequence in list_taco_sequences(root, actions):
        try:
            demos.append(read_taco_sequence(root, triplet, sequence, mano_dir))
        except DemonstrationError as error:
            errors.append(error)
    return demos, errors
