"""The task set: what the simulator consumes. One `.npz` file, loadable without pickle.

Layout: `manifest` (JSON: format version, build config, per-task scalars, per-asset scalars and the
rejected demonstrations with reasons), then arrays `task<i>.<name>` and `asset<j>.<name>`.
Positions are in the simulator's world frame (table top at `config.table_height`).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bidexhd.tasks.object_assets import ObjectAsset
from bidexhd.utils.cache import atomic_savez, digest
from bidexhd.utils.manifest_npz import load_manifest_npz

FORMAT = "bidexhd-taskset"
FORMAT_VERSION = 1
SPLITS = ("train", "test_comb", "test_new")
EXCLUDED = "excluded"
"""`Task.split` of a task in no split: replay validation marked it invalid (see `bidexhd.tasks.splits`)."""
TRAJECTORY_KEYS = (
    "tool_pos", "tool_quat", "object_pos", "object_quat",
    "left_wrist_pos", "left_wrist_quat", "right_wrist_pos", "right_wrist_quat",
    "left_fingertips", "right_fingertips",
    "left_palm_pos", "left_palm_quat", "right_palm_pos", "right_palm_quat",
)
CENTRE_KEYS = ("tool_grasp_centre", "object_grasp_centre", "tool_geometric_centre", "object_geometric_centre")


class TaskSetError(ValueError):
    pass


@dataclass
class Task:
    """One bimanual task: a demonstration placed in the simulator, with key frames and grasp centres."""

    task_id: str
    triplet: tuple[str, str, str]
    group: tuple[str, str, str]
    split: str
    source: str
    sequence: str
    fps: float
    tool_mesh: str
    object_mesh: str
    reference: int
    end: int
    reference_rule: str
    offset: np.ndarray
    trajectory: dict[str, np.ndarray]
    centres: dict[str, np.ndarray]
    valid: bool = True
    invalid_reason: str = ""

    @property
    def category(self) -> str:
        return self.group[0]

    @property
    def num_frames(self) -> int:
        return int(self.trajectory["tool_pos"].shape[0])

    @property
    def track_length(self) -> int:
        return self.end - self.reference + 1

    def tracked(self, key: str) -> np.ndarray:
        """The trajectory segment to track in stage 2 (reference..end inclusive)."""
        return self.trajectory[key][self.reference : self.end + 1]

    def scalars(self) -> dict[str, Any]:
        return {
            "task_id": self.task_id, "triplet": list(self.triplet), "group": list(self.group),
            "split": self.split, "source": self.source, "sequence": self.sequence, "fps": self.fps,
            "tool_mesh": self.tool_mesh, "object_mesh": self.object_mesh, "reference": self.reference,
            "end": self.end, "reference_rule": self.reference_rule, "valid": self.valid,
            "invalid_reason": self.invalid_reason,
        }


@dataclass
class TaskSet:
    name: str
    tasks: list[Task]
    assets: dict[str, ObjectAsset]
    config: dict[str, Any] = field(default_factory=dict)
    rejected: list[str] = field(default_factory=list)

    def groups(self) -> list[tuple[str, str, str]]:
        return sorted({t.group for t in self.tasks})

    def select(self, group: tuple[str, str, str] | None = None, split: str | None = None,
               valid_only: bool = True) -> list[Task]:
        return [t for t in self.tasks if (group is None or t.group == group)
                and (split is None or t.split == split) and (t.valid or not valid_only)]

    def task(self, task_id: str) -> Task:
        for t in self.tasks:
            if t.task_id == task_id:
                return t
        raise KeyError(f"no task '{task_id}' in task set '{self.name}'")

    def split_counts(self) -> dict[tuple[str, str, str], Counter]:
        counts: dict[tuple[str, str, str], Counter] = {}
        for t in self.tasks:
            counts.setdefault(t.group, Counter())[t.split] += 1
        return counts

    def _contents(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(manifest, arrays): exactly what `save` writes."""
        arrays: dict[str, np.ndarray] = {}
        asset_ids = sorted(self.assets)
        assets_meta = []
        for j, mesh_id in enumerate(asset_ids):
            a = self.assets[mesh_id]
            assets_meta.append({"mesh_id": mesh_id, "category": a.category, "mass": a.mass,
                                "mass_rule": a.mass_rule, "decomposition": a.decomposition,
                                "num_pieces": len(a.convex_pieces)})
            for key in ("visual_vertices", "visual_faces", "surface_points", "grasp_samples"):
                arrays[f"asset{j}.{key}"] = getattr(a, key)
            for k, piece in enumerate(a.convex_pieces):
                arrays[f"asset{j}.piece{k}"] = piece
        for i, t in enumerate(self.tasks):
            arrays[f"task{i}.offset"] = t.offset
            for key in TRAJECTORY_KEYS:
                arrays[f"task{i}.{key}"] = t.trajectory[key]
            for key in CENTRE_KEYS:
                arrays[f"task{i}.{key}"] = t.centres[key]
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "name": self.name, "config": self.config,
                    "rejected": self.rejected, "tasks": [t.scalars() for t in self.tasks],
                    "assets": assets_meta}
        return manifest, arrays

    def save(self, path: str | Path) -> Path:
        manifest, arrays = self._contents()
        return atomic_savez(Path(path), manifest=np.array(json.dumps(manifest)), **arrays)

    def content_hash(self) -> str:
        """Hash of everything `save` writes (not the file's bytes, which depend on compression): two task sets
        with the same hash have the same tasks, splits and meshes. Recordings store it to refuse another set."""
        manifest, arrays = self._contents()
        return digest(manifest, *(item for key in sorted(arrays) for item in (key, np.asarray(arrays[key]))))

    @classmethod
    def load(cls, path: str | Path) -> TaskSet:
        manifest, arrays = load_manifest_npz(Path(path), FORMAT, FORMAT_VERSION, "task set",
                                             "build one with `bidexhd tasks build`", TaskSetError)
        assets = {}
        for j, meta in enumerate(manifest["assets"]):
            assets[meta["mesh_id"]] = ObjectAsset(
                mesh_id=meta["mesh_id"], category=meta["category"], mass=meta["mass"],
                mass_rule=meta["mass_rule"], decomposition=meta["decomposition"],
                convex_pieces=[arrays[f"asset{j}.piece{k}"] for k in range(meta["num_pieces"])],
                **{key: arrays[f"asset{j}.{key}"]
                   for key in ("visual_vertices", "visual_faces", "surface_points", "grasp_samples")},
            )
        tasks = []
        for i, s in enumerate(manifest["tasks"]):
            tasks.append(Task(
                task_id=s["task_id"], triplet=tuple(s["triplet"]), group=tuple(s["group"]), split=s["split"],
                source=s["source"], sequence=s["sequence"], fps=s["fps"], tool_mesh=s["tool_mesh"],
                object_mesh=s["object_mesh"], reference=s["reference"], end=s["end"],
                reference_rule=s["reference_rule"], offset=arrays[f"task{i}.offset"],
                trajectory={key: arrays[f"task{i}.{key}"] for key in TRAJECTORY_KEYS},
                centres={key: arrays[f"task{i}.{key}"] for key in CENTRE_KEYS},
                valid=s["valid"], invalid_reason=s["invalid_reason"],
            ))
        return cls(manifest["name"], tasks, assets, manifest["config"], manifest["rejected"])
