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

from bidexhd.errors import TaskSetError
from bidexhd.tasks.object_assets import ObjectAsset
from bidexhd.tasks.taskset_fields import TaskSetFields
from bidexhd.utils.cache import atomic_savez, digest
from bidexhd.utils.npz_problems import unreadable_npz

FORMAT = "bidexhd-taskset"
FORMAT_VERSION = 1
SPLITS = ("train", "test_comb", "test_new")
EXCLUDED = "excluded"
DEFAULT_TASKSET = "tasks/grab_default.npz"
"""Where `bidexhd tasks build` writes the default task set, and where every command looks for it."""
"""`Task.split` of a task in no split: replay validation marked it invalid (see `bidexhd.tasks.splits`)."""
TRAJECTORY_KEYS = (
    "tool_pos", "tool_quat", "object_pos", "object_quat",
    "left_wrist_pos", "left_wrist_quat", "right_wrist_pos", "right_wrist_quat",
    "left_fingertips", "right_fingertips",
    "left_palm_pos", "left_palm_quat", "right_palm_pos", "right_palm_quat",
)
TRAJECTORY_SHAPES = {key: (4, 3) if key.endswith("fingertips") else (4,) if key.endswith("quat") else (3,)
                     for key in TRAJECTORY_KEYS}
"""Trailing shape of each trajectory array after its frame axis."""
CENTRE_KEYS = ("tool_grasp_centre", "object_grasp_centre", "tool_geometric_centre", "object_geometric_centre")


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
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except FileNotFoundError:
            raise TaskSetError(path, "<file>", "no such task set (build one with `bidexhd tasks build`)") from None
        except Exception as error:
            raise TaskSetError(path, "<file>", unreadable_npz(path, error)) from None
        fields = TaskSetFields(path, arrays)
        manifest = _manifest(fields)
        assets = {}
        for j, meta in enumerate(fields.value(manifest, "manifest.assets", list)):
            asset = _asset(fields, j, meta)
            assets[asset.mesh_id] = asset
        tasks = [_task(fields, i, scalars, assets)
                 for i, scalars in enumerate(fields.value(manifest, "manifest.tasks", list))]
        return cls(fields.value(manifest, "manifest.name", str), tasks, assets,
                   fields.value(manifest, "manifest.config", dict), fields.value(manifest, "manifest.rejected", list))


def _manifest(fields: TaskSetFields) -> dict[str, Any]:
    if "manifest" not in fields.arrays:
        raise TaskSetError(fields.path, "manifest", "array missing (not a task-set file)")
    try:
        manifest = json.loads(str(fields.arrays["manifest"]))
    except json.JSONDecodeError as error:
        raise TaskSetError(fields.path, "manifest", f"not valid JSON ({error})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or manifest.get("version") != FORMAT_VERSION:
        raise TaskSetError(fields.path, "manifest.format", f"not a {FORMAT} v{FORMAT_VERSION} file")
    return manifest


def _asset(fields: TaskSetFields, j: int, meta: Any) -> ObjectAsset:
    name = f"manifest.assets[{j}]"
    pieces = fields.value(meta, f"{name}.num_pieces", int)
    return ObjectAsset(
        mesh_id=fields.value(meta, f"{name}.mesh_id", str), category=fields.value(meta, f"{name}.category", str),
        mass=fields.value(meta, f"{name}.mass", float), mass_rule=fields.value(meta, f"{name}.mass_rule", str),
        decomposition=fields.value(meta, f"{name}.decomposition", str),
        convex_pieces=[fields.array(f"asset{j}.piece{k}", (None, 3)) for k in range(pieces)],
        visual_vertices=fields.array(f"asset{j}.visual_vertices", (None, 3)),
        visual_faces=fields.array(f"asset{j}.visual_faces", (None, 3), integer=True),
        surface_points=fields.array(f"asset{j}.surface_points", (None, 3)),
        grasp_samples=fields.array(f"asset{j}.grasp_samples", (None, 3)),
    )


def _task(fields: TaskSetFields, i: int, s: Any, assets: dict[str, ObjectAsset]) -> Task:
    name = f"manifest.tasks[{i}]"
    frames = fields.array(f"task{i}.tool_pos", (None, 3)).shape[0]
    trajectory = {key: fields.array(f"task{i}.{key}", (frames, *TRAJECTORY_SHAPES[key])) for key in TRAJECTORY_KEYS}
    reference, end = fields.value(s, f"{name}.reference", int), fields.value(s, f"{name}.end", int)
    if not 0 <= reference <= end < frames:
        raise TaskSetError(fields.path, f"{name}.end", f"key frames {reference}..{end} do not fit {frames} frames")
    split = fields.value(s, f"{name}.split", str)
    if split not in (*SPLITS, EXCLUDED):
        raise TaskSetError(fields.path, f"{name}.split", f"'{split}' is not one of {', '.join((*SPLITS, EXCLUDED))}")
    meshes = {role: fields.value(s, f"{name}.{role}_mesh", str) for role in ("tool", "object")}
    for role, mesh_id in meshes.items():
        if mesh_id not in assets:
            raise TaskSetError(fields.path, f"{name}.{role}_mesh", f"'{mesh_id}' has no asset in this file")
    return Task(
        task_id=fields.value(s, f"{name}.task_id", str), triplet=fields.triple(s, f"{name}.triplet"),
        group=fields.triple(s, f"{name}.group"), split=split, source=fields.value(s, f"{name}.source", str),
        sequence=fields.value(s, f"{name}.sequence", str), fps=fields.value(s, f"{name}.fps", float),
        tool_mesh=meshes["tool"], object_mesh=meshes["object"], reference=reference, end=end,
        reference_rule=fields.value(s, f"{name}.reference_rule", str), offset=fields.array(f"task{i}.offset", (3,)),
        trajectory=trajectory, centres={key: fields.array(f"task{i}.{key}", (3,)) for key in CENTRE_KEYS},
        valid=fields.value(s, f"{name}.valid", bool), invalid_reason=fields.value(s, f"{name}.invalid_reason", str),
    )
