"""MANO hand model: 21 joints (manopth order, metres) from TACO's pose, translation and shape.

The MANO files are licensed and cannot be shipped, so the user supplies them (`--mano-dir` or
$BIDEXHD_MANO_DIR). They are read with the restricted unpickler, never with plain pickle, and
the forward kinematics is smplx's (optional dependency, `pip install 'bidexhd[taco]'`).
"""

from __future__ import annotations

import contextlib
import io
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

from bidexhd.utils.safe_pickle import safe_load

MANO_MODEL_ENV = "BIDEXHD_MANO_DIR"
MANO_FILES = {"right": "MANO_RIGHT.pkl", "left": "MANO_LEFT.pkl"}
# MANO's own 16 joints: 0 wrist, then 3 each for index, middle, little, ring, thumb.
MANO_PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
# Fingertip vertices (thumb, index, middle, ring, little), as manopth picks them.
TIP_VERTICES = {"right": (745, 317, 444, 556, 673), "left": (745, 317, 445, 556, 673)}
# With the tips appended as joints 16-20, this gives manopth's order (thumb first, tips last).
MANOPTH_ORDER = (0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20)
NUM_VERTICES, NUM_FACES = 778, 1538


class ManoModelMissingError(FileNotFoundError):
    pass


def find_mano_model(side: str, mano_dir: str | Path | None = None) -> Path:
    """Path of MANO_RIGHT.pkl / MANO_LEFT.pkl in `mano_dir` (or $BIDEXHD_MANO_DIR, or its models/)."""
    if side not in MANO_FILES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    folder = mano_dir if mano_dir is not None else os.environ.get(MANO_MODEL_ENV)
    name = MANO_FILES[side]
    if folder:
        for candidate in (Path(folder) / name, Path(folder) / "models" / name):
            if candidate.is_file():
                return candidate
    where = f"not found in '{folder}'" if folder else "needed, but no MANO folder was given"
    raise ManoModelMissingError(
        f"MANO model {name} {where}. The MANO hand model is licensed by the Max Planck Institute and "
        "may not be redistributed, so bidexhd does not include it: register at https://mano.is.tue.mpg.de, "
        "accept the MANO licence, download the models yourself, and point bidexhd at the folder holding "
        f"MANO_RIGHT.pkl and MANO_LEFT.pkl with the option --mano-dir DIR or the environment variable "
        f"{MANO_MODEL_ENV}=DIR."
    )


def _import_smplx() -> Any:
    try:
        import smplx
    except ImportError:
        raise ImportError(
            "reading MANO hands needs the optional dependency smplx: pip install 'bidexhd[taco]'"
        ) from None
    return smplx


class ManoHand:
    """One side's MANO model, set up as TACO's manopth layer is (no PCA, flat hand mean)."""

    def __init__(self, side: str, mano_dir: str | Path | None = None):
        import torch

        smplx = _import_smplx()
        from smplx.utils import Struct

        self.side = side
        self.model_path = find_mano_model(side, mano_dir)
        data = safe_load(self.model_path)
        # smplx prints a warning that MANO has only 10 shape coefficients (which is normal).
        with contextlib.redirect_stdout(io.StringIO()):
            self.model = smplx.MANO(
                model_path=str(self.model_path), data_struct=Struct(**data), is_rhand=side == "right",
                use_pca=False, num_pca_comps=45, flat_hand_mean=True, dtype=torch.float64,
                create_global_orient=False, create_hand_pose=False, create_betas=False, create_transl=False,
            )
        self._tips = torch.tensor(TIP_VERTICES[side])
        self._order = torch.tensor(MANOPTH_ORDER)

    def joints21(self, hand_pose: np.ndarray, hand_trans: np.ndarray, betas: np.ndarray) -> np.ndarray:
        """(N, 21, 3) joints in metres for axis-angle poses (N, 48), wrist positions (N, 3), betas (10,)."""
        import torch

        hand_pose, hand_trans = np.asarray(hand_pose, float), np.asarray(hand_trans, float)
        betas = np.asarray(betas, float).reshape(-1)
        n = hand_pose.shape[0] if hand_pose.ndim == 2 else -1
        if hand_pose.shape != (n, 48) or hand_trans.shape != (n, 3) or betas.shape != (10,):
            raise ValueError(f"expected hand_pose (N, 48), hand_trans (N, 3), betas (10,); got "
                             f"{hand_pose.shape}, {hand_trans.shape}, {betas.shape}")
        pose = torch.from_numpy(hand_pose)
        with torch.no_grad():
            out = self.model(betas=torch.from_numpy(betas).expand(n, 10), global_orient=pose[:, :3],
                             hand_pose=pose[:, 3:])
            joints = torch.cat([out.joints, out.vertices[:, self._tips]], dim=1)[:, self._order]
        joints = joints.numpy()
        # As manopth with center_idx=0: TACO's hand_trans is the wrist position.
        return joints - joints[:, :1] + hand_trans[:, None]


# ---------------------------------------------------------------------------------------------
# A random MANO-shaped model for tests (the real one cannot be shipped).

class _ChumpyArray:
    """Written to pickles as chumpy.ch.Ch, the way real MANO files store some arrays."""

    def __init__(self, x: np.ndarray):
        self.x = x


class _ChumpyPickler(pickle._Pickler):  # the Python pickler lets save_global be overridden
    def save_global(self, obj: Any, name: str | None = None) -> None:
        if obj is _ChumpyArray:
            self.write(pickle.GLOBAL + b"chumpy.ch\nCh\n")
            self.memoize(obj)
        else:
            super().save_global(obj, name)


def _hand_skeleton(side: str) -> tuple[np.ndarray, np.ndarray]:
    """Rest joints (16, 3) in MANO order and tips (5, 3): palm down, fingers along +x, thumb on +y."""
    joints = np.zeros((16, 3))
    tips = np.zeros((5, 3))
    # finger -> (first MANO joint, tip slot, knuckle position, direction, phalanx lengths)
    fingers = {
        "index": (1, 1, (0.090, 0.025, 0.0), (1.0, 0.05, 0.0), (0.040, 0.025, 0.020)),
        "middle": (4, 2, (0.095, 0.005, 0.0), (1.0, 0.0, 0.0), (0.045, 0.028, 0.022)),
        "little": (7, 4, (0.080, -0.033, 0.0), (1.0, -0.1, 0.0), (0.030, 0.020, 0.018)),
        "ring": (10, 3, (0.088, -0.015, 0.0), (1.0, -0.05, 0.0), (0.042, 0.026, 0.020)),
        "thumb": (13, 0, (0.025, 0.025, -0.010), (0.7, 0.7, -0.1), (0.035, 0.032, 0.025)),
    }
    for first, tip, knuckle, direction, lengths in fingers.values():
        d = np.asarray(direction) / np.linalg.norm(direction)
        points = np.asarray(knuckle) + np.outer(np.cumsum((0.0, *lengths)), d)
        joints[first:first + 3], tips[tip] = points[:3], points[3]
    if side == "left":
        joints[:, 1] *= -1
        tips[:, 1] *= -1
    # Like the real model, the wrist is not at the origin, so the wrist centring matters.
    offset = np.array([0.096, 0.006, 0.006])
    return joints + offset, tips + offset


def random_mano_model(side: str = "right", seed: int = 0) -> dict[str, Any]:
    """A model dict with MANO's keys and shapes whose rest joints form a plausible hand."""
    rng = np.random.default_rng(seed)
    joints, tips = _hand_skeleton(side)
    parents = np.asarray(MANO_PARENTS)
    # Bones: joint -> child for the 15 non-root joints, and distal joint -> tip for the 5 fingers.
    last_joints = (15, 3, 6, 12, 9)  # thumb, index, middle, ring, little: matches the tip order
    bone_start = np.concatenate([parents[1:], last_joints])
    bone_end = np.concatenate([joints[1:], tips])
    bone = rng.integers(0, len(bone_start), NUM_VERTICES)
    t = rng.uniform(0, 1, (NUM_VERTICES, 1))
    vertices = (1 - t) * joints[bone_start[bone]] + t * bone_end[bone]
    vertices += rng.normal(0, 0.006, (NUM_VERTICES, 3))
    skin_joint = bone_start[bone]
    tip_slots = {**dict(zip(TIP_VERTICES["right"], range(5), strict=True)), 445: 2}  # 445: left middle
    for vertex, slot in tip_slots.items():
        vertices[vertex], skin_joint[vertex] = tips[slot], last_joints[slot]
    # Each joint is regressed from 4 vertices placed symmetrically around it.
    free = np.setdiff1d(np.arange(NUM_VERTICES), list(tip_slots))
    ring = rng.permutation(free)[:64].reshape(16, 4)
    offsets = 0.005 * np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    vertices[ring] = joints[:, None] + offsets
    regressor = scipy.sparse.csc_matrix(
        (np.full(64, 0.25), (np.repeat(np.arange(16), 4), ring.reshape(-1))), shape=(16, NUM_VERTICES)
    )
    weights = np.zeros((NUM_VERTICES, 16))
    weights[np.arange(NUM_VERTICES), skin_joint] = 1.0
    kintree = np.stack([np.where(parents < 0, 2**32 - 1, parents), np.arange(16)]).astype(np.int64)
    components, _ = np.linalg.qr(rng.normal(size=(45, 45)))
    return {
        "v_template": vertices,
        "shapedirs": _ChumpyArray(rng.normal(0, 0.002, (NUM_VERTICES, 3, 10))),
        "posedirs": rng.normal(0, 1e-4, (NUM_VERTICES, 3, 135)),
        "J_regressor": regressor,
        "J": joints,
        "weights": weights,
        "kintree_table": kintree,
        "f": (np.arange(NUM_FACES)[:, None] + np.arange(3)) % NUM_VERTICES,
        "hands_components": components,
        "hands_mean": rng.normal(0, 0.1, 45),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


def write_mano_pickle(path: str | Path, model: dict[str, Any]) -> Path:
    """Write a model dict as a protocol-2 pickle, `_ChumpyArray`s as chumpy.ch.Ch like the real files."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as file:
        _ChumpyPickler(file, protocol=2).dump(model)
    return path


def write_random_mano_model(path: str | Path, side: str = "right", seed: int = 0) -> Path:
    return write_mano_pickle(path, random_mano_model(side, seed))
