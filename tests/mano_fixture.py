"""A random MANO-shaped model for tests: the real one is licensed and cannot be shipped."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

from bidexhd.datasets.mano import MANO_PARENTS, NUM_FACES, NUM_VERTICES, TIP_VERTICES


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
