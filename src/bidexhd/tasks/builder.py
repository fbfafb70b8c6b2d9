"""Demonstrations in, task set out: key frames, placement, grasp centres, object assets and splits."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from bidexhd.assets.registry import AssetRegistry, UnknownMeshError
from bidexhd.demonstrations.format import Demonstration
from bidexhd.errors import TaskSetError
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.grasp_centre import geometric_centre, grasp_centre
from bidexhd.tasks.keyframes import find_key_frames, hands_at_objects
from bidexhd.tasks.object_assets import ObjectAsset, build_object_asset
from bidexhd.tasks.placement import placed_trajectory, task_offset
from bidexhd.tasks.splits import assign_all_splits
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.progress import progress


class TaskRejected(ValueError):
    pass


def group_key(demo: Demonstration) -> tuple[str, str, str]:
    """Task suites name the semantic group in meta; otherwise the triplet is the group (paper)."""
    return tuple(demo.meta.get("group", demo.triplet))  # type: ignore[return-value]


def sequence_order(demo: Demonstration) -> tuple[float, str]:
    return (float(demo.meta.get("group_order", np.inf)), demo.name)


def build_task(demo: Demonstration, assets: dict[str, ObjectAsset], config: TaskBuildConfig) -> Task:
    tool, obj = assets[demo.meta["tool_mesh"]], assets[demo.meta["object_mesh"]]
    at_objects = None
    if config.reference_contact_distance is not None:
        at_objects = hands_at_objects(demo, tool.grasp_samples, obj.grasp_samples, config.reference_contact_distance)
    keys = find_key_frames(demo, config, at_objects)
    if keys.end - keys.reference + 1 < config.min_track_frames:
        raise TaskRejected(f"{demo.path}: tracked segment has {keys.end - keys.reference + 1} frames "
                           f"(reference {keys.reference}, end {keys.end}); needs {config.min_track_frames}")
    ref = keys.reference
    centres = {
        "tool_grasp_centre": grasp_centre(tool.grasp_samples, demo.right_wrist_pos[ref],
                                          demo.right_fingertips[ref], demo.tool_pos[ref], demo.tool_quat[ref],
                                          config.grasp_neighbours),
        "object_grasp_centre": grasp_centre(obj.grasp_samples, demo.left_wrist_pos[ref],
                                            demo.left_fingertips[ref], demo.object_pos[ref],
                                            demo.object_quat[ref], config.grasp_neighbours),
        "tool_geometric_centre": geometric_centre(tool.grasp_samples),
        "object_geometric_centre": geometric_centre(obj.grasp_samples),
    }
    offset = task_offset(demo, tool, obj, config)
    return Task(
        task_id=f"{demo.meta['source']}/{demo.name}", triplet=demo.triplet, group=group_key(demo),
        split="train", source=str(demo.meta["source"]), sequence=demo.name, fps=demo.fps,
        tool_mesh=tool.mesh_id, object_mesh=obj.mesh_id, reference=ref, end=keys.end,
        reference_rule=keys.reference_rule, offset=offset,
        trajectory=placed_trajectory(demo, offset, config), centres=centres,
    )


def build_taskset(demos: Iterable[Demonstration], name: str, registry: AssetRegistry,
                  config: TaskBuildConfig | None = None, rejected: Iterable[str] = (),
                  show_progress: bool = True) -> TaskSet:
    """Build every demonstration into a task; failures are listed in `TaskSet.rejected`."""
    config = config or TaskBuildConfig()
    wanted = {tuple(g) for g in config.groups}
    demos = sorted((d for d in demos if not wanted or group_key(d) in wanted),
                   key=lambda d: (group_key(d), sequence_order(d)))
    rejected = list(rejected)
    assets: dict[str, ObjectAsset] = {}
    broken: dict[str, str] = {}
    mesh_ids = sorted({d.meta[k] for d in demos for k in ("tool_mesh", "object_mesh")})
    for mesh_id in progress(mesh_ids, "object assets", show_progress):
        try:
            assets[mesh_id] = build_object_asset(mesh_id, registry, config)
        except (UnknownMeshError, ValueError) as error:  # one bad mesh rejects its demonstrations, not the build
            broken[mesh_id] = str(error)
    tasks: list[Task] = []
    for demo in progress(demos, "building tasks", show_progress):
        try:
            for key in ("tool_mesh", "object_mesh"):
                if demo.meta[key] in broken:
                    raise TaskRejected(f"{demo.path}: field 'meta.{key}': mesh '{demo.meta[key]}' cannot be "
                                       f"built ({broken[demo.meta[key]]})")
            tasks.append(build_task(demo, assets, config))
        except TaskRejected as error:
            rejected.append(str(error))
    if not tasks:
        reasons = f"; first: {rejected[0]}" if rejected else ""
        raise TaskSetError(name, "<demonstrations>", f"no task could be built ({len(rejected)} demonstration(s) "
                           f"rejected{reasons})")
    assign_all_splits(tasks, config)  # tasks are in (group, sequence) order
    used = {m for t in tasks for m in (t.tool_mesh, t.object_mesh)}
    return TaskSet(name, tasks, {k: v for k, v in assets.items() if k in used}, config.to_dict(), rejected)
