"""Place a demonstration in the simulator's world and map human wrists to robot palm targets.

One translation per task: the tool–object midpoint of the first frame goes to `workspace_centre`,
and the z offset puts the lower object's lowest point on the table (paper B.1: "a translation offset
in z-axis ... to keep all the objects at the same initial height"). No rotation is applied, as in
the paper. Palm targets are the human wrist pose moved by `palm_offset` in the hand frame.
"""

from __future__ import annotations

import numpy as np

from bidexhd.demonstrations.format import ARRAY_KEYS, Demonstration
from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.object_assets import ObjectAsset
from bidexhd.utils.rotations import rotate


def task_offset(demo: Demonstration, tool: ObjectAsset, obj: ObjectAsset, config: TaskBuildConfig) -> np.ndarray:
    midpoint = 0.5 * (demo.tool_pos[0, :2] + demo.object_pos[0, :2])
    lowest = min(demo.tool_pos[0, 2] + tool.lowest_z(demo.tool_quat[0]),
                 demo.object_pos[0, 2] + obj.lowest_z(demo.object_quat[0]))
    centre = np.asarray(config.workspace_centre, dtype=float)
    return np.array([*(centre - midpoint), config.table_height + config.table_clearance - lowest])


def placed_trajectory(demo: Demonstration, offset: np.ndarray, config: TaskBuildConfig) -> dict[str, np.ndarray]:
    trajectory = {}
    for key in ARRAY_KEYS:
        value = getattr(demo, key)
        trajectory[key] = value if key.endswith("_quat") else value + offset
    palm_offset = np.asarray(config.palm_offset, dtype=float)
    for side in ("left", "right"):
        quat = trajectory[f"{side}_wrist_quat"]
        trajectory[f"{side}_palm_pos"] = trajectory[f"{side}_wrist_pos"] + rotate(quat, palm_offset)
        trajectory[f"{side}_palm_quat"] = quat
    return trajectory
