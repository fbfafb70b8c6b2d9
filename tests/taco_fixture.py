"""A tiny TACO-layout dataset (2 sequences, 8 frames) plus a random MANO-shaped model, for tests."""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from mano_fixture import write_random_mano_model

TRIPLET = "(pour in some, teapot, cup)"
SEQUENCES = ("20231105_019", "20231105_020")
TOOL_ID, TARGET_ID = "013", "107"
# Box sizes in centimetres, as TACO's Object_Models are.
TOOL_SIZE_CM, TARGET_SIZE_CM = (12.0, 8.0, 10.0), (7.0, 7.0, 9.0)
NUM_FRAMES = 8


@dataclass
class TacoFixture:
    root: Path
    mano_dir: Path
    triplet: str = TRIPLET
    sequences: tuple[str, ...] = SEQUENCES
    # sequence -> name -> array, the values written to disk
    written: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


def write_box_obj(path: Path, size: tuple[float, float, float]) -> None:
    corners = (np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)]) - 0.5) * size
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def random_poses(rng: np.random.Generator, n: int, centre: tuple[float, float, float]) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(rng.normal(0, 0.5, (n, 3))).as_matrix()
    poses[:, :3, 3] = np.asarray(centre) + rng.normal(0, 0.02, (n, 3))
    return poses


def write_hand(folder: Path, side: str, pose: np.ndarray, trans: np.ndarray, per_frame_files: bool) -> None:
    frames = {f"{i:05d}": {"hand_pose": torch.tensor(p, dtype=torch.float32),
                           "hand_trans": torch.tensor(t, dtype=torch.float32)}
              for i, (p, t) in enumerate(zip(pose, trans, strict=True))}
    if per_frame_files:
        (folder / f"{side}_hand").mkdir(parents=True)
        for i, frame in enumerate(frames.values()):
            (folder / f"{side}_hand" / f"hand_{i + 1:05d}.pkl").write_bytes(pickle.dumps(frame))
    else:
        (folder / f"{side}_hand.pkl").write_bytes(pickle.dumps(frames))


def make_taco_root(base: Path, seed: int = 0) -> TacoFixture:
    """Write the dataset under base/taco and the MANO models under base/mano."""
    rng = np.random.default_rng(seed)
    fixture = TacoFixture(root=base / "taco", mano_dir=base / "mano")
    write_random_mano_model(fixture.mano_dir / "MANO_RIGHT.pkl", "right", seed)
    write_random_mano_model(fixture.mano_dir / "MANO_LEFT.pkl", "left", seed + 1)
    write_box_obj(fixture.root / "Object_Models" / f"{TOOL_ID}_cm.obj", TOOL_SIZE_CM)
    write_box_obj(fixture.root / "Object_Models" / f"{TARGET_ID}_cm.obj", TARGET_SIZE_CM)
    for index, sequence in enumerate(SEQUENCES):
        hand_dir = fixture.root / "Hand_Poses" / TRIPLET / sequence
        obj_dir = fixture.root / "Object_Poses" / TRIPLET / sequence
        hand_dir.mkdir(parents=True)
        obj_dir.mkdir(parents=True)
        written = {
            "tool": random_poses(rng, NUM_FRAMES, (0.1, 0.0, 0.15)),
            "target": random_poses(rng, NUM_FRAMES, (-0.1, 0.0, 0.1)),
        }
        np.save(obj_dir / f"tool_{TOOL_ID}.npy", written["tool"])
        np.save(obj_dir / f"target_{TARGET_ID}.npy", written["target"])
        for side, x in (("left", -0.15), ("right", 0.15)):
            # float32 like TACO's tensors, so tests can compare exactly
            pose = rng.normal(0, 0.3, (NUM_FRAMES, 48)).astype(np.float32).astype(np.float64)
            trans = (np.array([x, -0.1, 0.12]) + rng.normal(0, 0.01, (NUM_FRAMES, 3))).astype(np.float32)
            trans = trans.astype(np.float64)
            # The second sequence stores the left hand as one file per frame and has no left shape file.
            write_hand(hand_dir, side, pose, trans, per_frame_files=index == 1 and side == "left")
            written[f"{side}_pose"], written[f"{side}_trans"] = pose, trans
            if index == 0 or side == "right":
                betas = rng.normal(0, 1, 10).astype(np.float32).astype(np.float64)
                (hand_dir / f"{side}_hand_shape.pkl").write_bytes(
                    pickle.dumps({"hand_shape": torch.tensor(betas, dtype=torch.float32)}))
                written[f"{side}_betas"] = betas
            else:
                written[f"{side}_betas"] = np.zeros(10)
        fixture.written[sequence] = written
    return fixture


def make_taco_group(base: Path, triplet: str, sequences: dict[str, tuple[str, str]], num_frames: int = 40,
                    seed: int = 0) -> TacoFixture:
    """A TACO-layout dataset of one triplet folder: sequence -> (tool id, target id), every object a box and
    every frame random, long enough for a task to be built from each sequence. MANO models under base/mano."""
    rng = np.random.default_rng(seed)
    fixture = TacoFixture(root=base / "taco", mano_dir=base / "mano", triplet=triplet, sequences=tuple(sequences))
    write_random_mano_model(fixture.mano_dir / "MANO_RIGHT.pkl", "right", seed)
    write_random_mano_model(fixture.mano_dir / "MANO_LEFT.pkl", "left", seed + 1)
    for sequence, (tool_id, target_id) in sequences.items():
        obj_dir = fixture.root / "Object_Poses" / triplet / sequence
        hand_dir = fixture.root / "Hand_Poses" / triplet / sequence
        obj_dir.mkdir(parents=True)
        hand_dir.mkdir(parents=True)
        for role, object_id, size, centre in (("tool", tool_id, TOOL_SIZE_CM, (0.1, 0.0, 0.15)),
                                              ("target", target_id, TARGET_SIZE_CM, (-0.1, 0.0, 0.1))):
            write_box_obj(fixture.root / "Object_Models" / f"{object_id}_cm.obj", size)
            np.save(obj_dir / f"{role}_{object_id}.npy", random_poses(rng, num_frames, centre))
        for side, x in (("left", -0.15), ("right", 0.15)):
            trans = np.array([x, -0.1, 0.12]) + rng.normal(0, 0.01, (num_frames, 3))
            write_hand(hand_dir, side, rng.normal(0, 0.3, (num_frames, 48)), trans, per_frame_files=False)
            (hand_dir / f"{side}_hand_shape.pkl").write_bytes(
                pickle.dumps({"hand_shape": torch.tensor(rng.normal(0, 1, 10), dtype=torch.float32)}))
    return fixture
