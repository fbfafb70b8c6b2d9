"""Palm poses for the reference hands: object poses from the demonstration and the scene, the wrist solver (palm
pose → wrist or arm joints, and back), and minimum-jerk pose paths."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.retarget import Retargeter, floating_wrist_branches, nearest_branch
from bidexhd.sim.scene import Scene
from bidexhd.sim.wrist_chart import hinge_rotation, identity_charts, with_charts
from bidexhd.tasks.taskset import Task
from bidexhd.utils.rotations import matrix_to_quat, quat_to_matrix


def pose(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = mat, pos
    return out


def object_pose(task: Task, side: str, frame: int) -> np.ndarray:
    key = leap.HANDED_OBJECT[side]
    return pose(task.trajectory[f"{key}_pos"][frame], quat_to_matrix(task.trajectory[f"{key}_quat"][frame]))


def start_pose(scene: Scene, side: str) -> np.ndarray:
    adr = scene.sides[side].object_qpos_adr
    return pose(scene.initial_qpos[adr:adr + 3], quat_to_matrix(scene.initial_qpos[adr + 3:adr + 7]))


class WristSolver:
    """Wrist (floating: closed form) or arm (palm-only differential IK, warm-started) joints for a palm pose."""

    def __init__(self, scene: Scene, retargeter: Retargeter, charts: np.ndarray | None = None):
        self.charts = identity_charts() if charts is None else charts
        self.scene = replace(scene, model=with_charts(scene.model, self.charts))
        self.retargeter = retargeter
        self.data = mujoco.MjData(self.scene.model)
        self._retargeted = (scene.model, mujoco.MjData(scene.model))

    def solve(self, side: str, palm: np.ndarray, previous: np.ndarray) -> np.ndarray:
        return self.solve_path(side, palm[None], previous)[0]

    def _solve_arm(self, side: str, palm: np.ndarray, previous: np.ndarray) -> np.ndarray:
        import mink

        quat = matrix_to_quat(palm[:3, :3])
        rt = self.retargeter
        conf, index = rt.configuration, self.scene.sides[side]
        adr = index.qpos_adr[: leap.WRIST_DOF]
        q = conf.q
        q[adr] = previous
        conf.update(q)
        rt.palm_tasks[side].set_target(mink.SE3(np.concatenate([quat, palm[:3, 3]])))
        for _ in range(rt.config.reseed_iterations):
            velocity = mink.solve_ik(conf, [rt.palm_tasks[side]], 1.0, rt.config.solver, damping=rt.config.damping,
                                     limits=rt.limits[:1])
            conf.integrate_inplace(velocity, 1.0)
            if np.abs(velocity).max() < rt.config.step_tolerance:
                break
        return conf.q[adr].copy()

    def solve_path(self, side: str, palms: np.ndarray | list[np.ndarray], previous: np.ndarray) -> np.ndarray:
        """(T, 6): `solve` along palm poses (T, 4, 4), each warm-started from the one before (the first from
        `previous`). The floating wrist's closed form runs on all poses at once; only the branch choice is serial."""
        palms = np.asarray(palms, dtype=float).reshape(-1, 4, 4)
        out = np.empty((len(palms), leap.WRIST_DOF))
        if not len(palms):
            return out
        if self.scene.config.embodiment != "floating":
            for t, palm in enumerate(palms):
                previous = out[t] = self._solve_arm(side, palm, previous)
            return out
        rotations = quat_to_matrix(matrix_to_quat(palms[:, :3, :3]))  # normalised, as a w-x-y-z target would be
        slides, branches = floating_wrist_branches(self.scene, side, palms[:, :3, 3], rotations,
                                                   self.charts[leap.SIDES.index(side)])
        for t in range(len(palms)):
            wrist = np.concatenate([slides[t], nearest_branch(branches[t], previous)])
            previous = out[t] = _unwrap(wrist, previous)
        return out

    def palm(self, side: str, joints: np.ndarray) -> np.ndarray:
        """Forward kinematics: the palm site pose (4×4) of a side's 22 joints (hinges on this solver's charts)."""
        return self._palm(self.scene.model, self.data, side, joints)

    def retargeted_palm(self, side: str, joints: np.ndarray) -> np.ndarray:
        """The same for the retargeting's joints, whose hinges are on the world-aligned chart."""
        return self._palm(*self._retargeted, side, joints)

    def _palm(self, model: mujoco.MjModel, data: mujoco.MjData, side: str, joints: np.ndarray) -> np.ndarray:
        index = self.scene.sides[side]
        data.qpos[:] = self.scene.initial_qpos
        data.qpos[index.qpos_adr] = joints
        mujoco.mj_kinematics(model, data)
        return pose(data.site_xpos[index.palm_site_id].copy(), data.site_xmat[index.palm_site_id].reshape(3, 3).copy())

    def hinge_rotations(self, side: str, rows: np.ndarray) -> np.ndarray:
        """(T, 3, 3): the rotation the wrist hinges make at each row (22 joints) of this solver's reference."""
        chart = self.charts[leap.SIDES.index(side)]
        return np.stack([hinge_rotation(r[3:leap.WRIST_DOF], chart) for r in rows])


def _unwrap(wrist: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Hinge angles moved by whole turns to the nearest of `previous` where the joint range allows it."""
    out = wrist.copy()
    for k in range(3, leap.WRIST_DOF):
        candidate = previous[k] + (out[k] - previous[k] + math.pi) % (2 * math.pi) - math.pi
        if abs(candidate) <= leap.WRIST_HINGE_RANGE:
            out[k] = candidate
    return out


def min_jerk(steps: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, steps + 1)[1:]
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def pose_path(start: np.ndarray, end: np.ndarray, speed: float, turn_speed: float, dt: float,
               min_steps: int = 1) -> list[np.ndarray]:
    """Poses from `start` (excluded) to `end` (included) with a minimum-jerk profile whose mean speeds are at most
    `speed` (m/s) and `turn_speed` (rad/s)."""
    distance = np.linalg.norm(end[:3, 3] - start[:3, 3])
    rotations = Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]]))
    angle = (rotations[0].inv() * rotations[1]).magnitude()
    steps = max(min_steps, math.ceil(max(distance / speed, angle / turn_speed) / dt))
    s = min_jerk(steps)
    turns = Slerp([0.0, 1.0], rotations)(s).as_matrix()
    return [pose(start[:3, 3] + k * (end[:3, 3] - start[:3, 3]), m) for k, m in zip(s, turns, strict=True)]


def placed_palm(scene: Scene, task: Task, side: str, joints: np.ndarray, solver: WristSolver) -> np.ndarray:
    """The human's palm relative to the object at the reference frame g, put on the object's simulated start pose
    (the placed grasp, before any adjust); `joints`: the side's retargeted joints."""
    g = task.reference
    relative = np.linalg.inv(object_pose(task, side, g)) @ solver.retargeted_palm(side, joints[g])
    return start_pose(scene, side) @ relative


def object_centre(task: Task, side: str, object_pose: np.ndarray) -> np.ndarray:
    """(3,): the world position of a side's object's geometric centre with the object at `object_pose`."""
    return (object_pose @ np.append(task.centres[f"{leap.HANDED_OBJECT[side]}_geometric_centre"], 1.0))[:3]
