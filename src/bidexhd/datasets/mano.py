"""MANO hand model: 21 joints (manopth order, metres) from TACO's pose, translation and shape.

The MANO files are licensed and cannot be shipped, so the user supplies them (`--mano-dir` or
$BIDEXHD_MANO_DIR). They are read with the restricted unpickler, never with plain pickle, and
the forward kinematics is smplx's (optional dependency, `pip install 'bidexhd[taco]'`).
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path
from typing import Any

import numpy as np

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
