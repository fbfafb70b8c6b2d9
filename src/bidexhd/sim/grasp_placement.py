"""Where the reference hands grasp: the pre-shaped hand and its pre-grasp, grasps turned clear of the table
(sim/table_clearance.py), and the direction from each palm to its object (the grasp search's reach)."""

from __future__ import annotations

import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.grasp_search import GraspAdjust
from bidexhd.sim.reference_config import ReferenceConfig
from bidexhd.sim.reference_poses import WristSolver, object_centre, object_pose, placed_palm, start_pose
from bidexhd.sim.scene import Scene
from bidexhd.sim.table_clearance import TableClearance, clearing_offset, tilts
from bidexhd.tasks.taskset import Task

# Flexion joints of the LEAP hand (positive = closing); the abduction ("rot") joints are not squeezed.
FLEXION = np.array([j for j, name in enumerate(leap.HAND_JOINTS) if not name.endswith("_rot")
                    and name != "th_cmc"]) + leap.WRIST_DOF


def preshaped(scene: Scene, side: str, hand: np.ndarray, config: ReferenceConfig) -> np.ndarray:
    """The grasp's 16 finger joints with the flexion joints opened by `preshape_opening`, within their range."""
    low = scene.sides[side].ctrl_range[leap.WRIST_DOF:, 0]
    opening = np.zeros(leap.HAND_DOF)
    opening[FLEXION - leap.WRIST_DOF] = config.preshape_opening
    return np.maximum(hand - opening, np.minimum(low, hand))


def pregrasp(task: Task, side: str, start: np.ndarray, grasp: np.ndarray, standoff: float) -> np.ndarray:
    """The grasp's palm pose moved `standoff` back along the line from the object's centre (object at `start`)."""
    away = grasp[:3, 3] - object_centre(task, side, start)
    out = grasp.copy()
    out[:3, 3] += standoff * away / max(np.linalg.norm(away), 1e-9)
    return out


def table_cleared(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: WristSolver,
                   config: ReferenceConfig) -> tuple[dict[str, GraspAdjust], dict]:
    """Per side, the palm offset that turns the placed grasp clear of the table (sim/table_clearance.py), and a
    summary per side."""
    g, rotations = task.reference, tilts(6, config.max_tilt, 12)
    adjusts, summary = {}, {}
    for side in leap.SIDES:
        grasp = joints[side][g, leap.WRIST_DOF:]
        squeezed = grasp.copy()
        squeezed[FLEXION - leap.WRIST_DOF] += config.grip_squeeze
        hands = [squeezed] + ([preshaped(scene, side, grasp, config)] if config.grasp_approach == "preshape" else [])
        previous = joints[side][g, : leap.WRIST_DOF]
        offset, summary[side] = clearing_offset(
            TableClearance(solver.scene, side), lambda pose, s=side, q=previous: solver.solve(s, pose, q),
            placed_palm(scene, task, side, joints[side], solver), hands,
            object_centre(task, side, start_pose(scene, side)), config.table_margin, rotations)
        adjusts[side] = GraspAdjust(offset)
    return adjusts, summary


def towards_objects(task: Task, joints: dict[str, np.ndarray], solver: WristSolver) -> dict[str, np.ndarray]:
    """Per side, the unit vector in the human palm's frame (reference frame) to its object's geometric centre."""
    out = {}
    for side in leap.SIDES:
        palm = solver.retargeted_palm(side, joints[side][task.reference])
        centre = object_centre(task, side, object_pose(task, side, task.reference))
        local = (np.linalg.inv(palm) @ np.append(centre, 1.0))[:3]
        out[side] = local / max(np.linalg.norm(local), 1e-9)
    return out
