"""Grasps that clear the table: the placed human grasp turned about its object's centre until the hand is above it.

The reference (`reference_hands.py`) takes the human's palm pose relative to the object at the reference frame g and
places it on the object's simulated start pose S. Where the human had turned the object by frame g (a knife lifted
and tilted, a cup raised to the mouth), or where the object rests lower than in the human's room, that placed palm
lies under the table top: on the default suite 29 of 36 Train tasks put a hand geom 0.3–12.7 cm into the table at
the grasp (BENCHMARKS.md, session 14). The servos then press the hand against the table and the fingers never
reach the object.

So the placed grasp is turned rigidly about the object's geometric centre c (at S) by the smallest tilt, from a
fixed set of tilt axes in the horizontal plane and tilt angles, at which every collision geom of the hand keeps
`margin` above the table, for each hand pose given (the closed grasp, and the open pre-shape). Turning about c keeps
the hand where it was on a round object; where no tilt clears, the tilt with the most clearance is kept and the
palm is raised by what is missing. The change is a rigid palm-frame offset (`GraspAdjust.offset`): applied to the
grasp, the carry and the tracked segment alike, it changes how the object is held, not the path it is carried on.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.scene import Scene

Solve = Callable[[np.ndarray], np.ndarray]
"""A palm pose (4×4) → the side's wrist joints (6) that place it."""


def tilts(steps: int, max_tilt: float, headings: int) -> list[np.ndarray]:
    """Rotations to try, smallest first: the identity, then each tilt angle (`steps` up to `max_tilt`) about each
    of `headings` horizontal axes."""
    out = [np.eye(3)]
    for angle in np.linspace(max_tilt / steps, max_tilt, steps):
        for heading in np.arange(headings) * 2 * np.pi / headings:
            axis = np.array([np.cos(heading), np.sin(heading), 0.0])
            out.append(Rotation.from_rotvec(angle * axis).as_matrix())
    return out


class TableClearance:
    """Clearance of one side's hand above the table for palm poses and finger joints (kinematics only)."""

    def __init__(self, scene: Scene, side: str):
        model = scene.model
        self.scene, self.side = scene, side
        self.data = mujoco.MjData(model)
        self.table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
        prefix = leap.PREFIX[side]
        self.hand_geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]
                           if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) or "")
                           .startswith(prefix)]

    def clearance(self, wrist: np.ndarray, hand: np.ndarray, reach: float = 0.2) -> float:
        """m: the smallest signed distance from the hand's collision geoms to the table (negative: inside it)."""
        data, model = self.data, self.scene.model
        data.qpos[:] = self.scene.initial_qpos
        data.qpos[self.scene.sides[self.side].qpos_adr] = np.concatenate([wrist, hand])
        mujoco.mj_kinematics(model, data)
        return min(mujoco.mj_geomDistance(model, data, g, self.table, reach, None) for g in self.hand_geoms)


def clearing_offset(clearance: TableClearance, solve: Solve, palm: np.ndarray, hands: Sequence[np.ndarray],
                    centre: np.ndarray, margin: float, rotations: Sequence[np.ndarray]) -> tuple[np.ndarray, dict]:
    """The palm-frame offset (4×4) that turns `palm` about `centre` (world) by the first of `rotations` whose hand,
    with every finger pose of `hands`, clears the table by `margin` (else the most clearing one, raised by what is
    missing); and a summary: clearance before and after (m), the tilt (rad) and the lift (m)."""

    def turned(rotation: np.ndarray) -> np.ndarray:
        about = np.eye(4)
        about[:3, :3], about[:3, 3] = rotation, centre - rotation @ centre
        return about @ palm

    def worst(pose: np.ndarray) -> float:
        wrist = solve(pose)
        return min(clearance.clearance(wrist, hand) for hand in hands)

    before = worst(palm)
    best, best_clearance = np.eye(3), before
    for rotation in rotations:
        value = worst(turned(rotation))
        if value >= margin or value > best_clearance:
            best, best_clearance = rotation, value
        if value >= margin:
            break
    pose = turned(best)
    lift = max(0.0, margin - best_clearance)
    pose[2, 3] += lift
    after = worst(pose) if lift > 0 else best_clearance
    offset = np.linalg.inv(palm) @ pose
    summary = {"table_clearance_m": float(before), "cleared_m": float(after),
               "tilt_rad": float(Rotation.from_matrix(best).magnitude()), "lift_m": float(lift)}
    return offset, summary
