"""Retarget human hands to robot joints with mink (paper §4.2): hand joints from the fingertips, arm or
floating-wrist joints from the palm pose, one differential-IK QP per iteration for both sides together.

Per frame the QP holds, for each side: a `FrameTask` on the palm site (pose of the task's palm target),
position-only `FrameTask`s on the four tip sites (human fingertips scaled about the palm target by
`tip_scale`), a `PostureTask` toward the open hand, `ConfigurationLimit` (joint limits) and a
`CollisionAvoidanceLimit` between the finger geoms and both objects' convex pieces. The objects sit at
their demonstration pose (free-joint qpos set each frame) and are frozen: their columns are removed from
the collision rows so the QP cannot push an object away instead of moving a finger. The palm is not in
the avoidance set on purpose: a palm target inside an object is a defect of the task, which replay
validation should see as penetration rather than hide as a palm error. Each frame starts from the
previous solution (the first from q = 0, with more iterations).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.scene import Scene
from bidexhd.tasks.taskset import Task
from bidexhd.utils.rotations import quat_distance


@dataclass(kw_only=True)
class RetargetConfig:
    tip_scale: float = 1.1
    """Fingertip targets = palm target + tip_scale × (human tip − palm target). LEAP is ~1.25× a human hand."""
    palm_position_cost: float = 1.0
    """Weight of the palm position error (per metre)."""
    palm_orientation_cost: float = 0.3
    """Weight of the palm orientation error (per radian)."""
    tip_cost: float = 0.5
    """Weight of each fingertip position error (per metre)."""
    posture_cost: float = 1e-3
    """Weight pulling the hand joints toward the open hand (q = 0); wrist and arm joints get a tenth."""
    damping: float = 1e-3
    """Levenberg–Marquardt damping of the QP: keeps steps bounded near singularities."""
    iterations: int = 8
    """Max IK iterations per frame after the first (warm-started from the previous frame)."""
    first_iterations: int = 150
    """Max IK iterations for the first frame, which starts from q = 0."""
    step_tolerance: float = 1e-4
    """Stop iterating a frame once the largest joint step is below this (rad or m)."""
    avoid_collisions: bool = True
    """Keep finger geoms out of the objects with mink's CollisionAvoidanceLimit."""
    collision_min_distance: float = 0.0
    """Distance the fingers must keep from the objects (m); 0 allows touching."""
    collision_detection_distance: float = 0.01
    """Finger–object pairs closer than this (m) get an avoidance constraint."""
    collision_gain: float = 0.5
    """Share of the remaining finger–object gap an iteration may close, in (0, 1]."""
    push_out_cost: float = 100.0
    """Weight of moving penetrating fingers out of the objects (per metre), against `tip_cost`."""
    frame_stride: int = 1
    """Solve every k-th frame (and the last) and interpolate joints linearly in between."""
    solver: str = "daqp"
    """qpsolvers backend."""


@dataclass
class RetargetResult:
    """Joint trajectories and per-frame errors of one task; arrays are keyed by side ("left", "right")."""

    task_id: str
    embodiment: str
    joints: dict[str, np.ndarray]
    """(N, 22): 6 wrist or arm joints, then the 16 LEAP joints, in `SideIndex.qpos_adr` order."""
    palm_position_error: dict[str, np.ndarray]
    """(N,) m between the palm site and the palm target."""
    palm_rotation_error: dict[str, np.ndarray]
    """(N,) rad between the palm site and the palm target orientation."""
    tip_error: dict[str, np.ndarray]
    """(N, 4) m between the tip sites and the human fingertips (unscaled)."""
    seconds: float


class FingerContacts:
    """Finger–object contact rows of the current configuration, shared by `HoldLimit` and `PushOutTask`.

    Pairs come from MuJoCo's own broad- and narrow-phase (`mj_collision` on a model copy where only
    finger–object pairs collide and objects have a margin of `detection_distance`): the 60 finger geoms ×
    up to 41 object pieces cost one C call, where mink's CollisionAvoidanceLimit queries pairs one by one.
    Row k is the approach rate of contact k, `G[k] @ v`, using only the hand joints' columns: the objects,
    frozen at their demonstration pose, are never pushed, and the palm keeps priority (no finger holds the
    wrist or arm back). `slack[k] = gain × (distance − min_distance)` is the approach the step may take.
    """

    def __init__(self, scene: Scene, detection_distance: float, min_distance: float, gain: float):
        model = copy.copy(scene.model)  # the scene's own contact settings stay untouched
        fingers = [g for side in scene.sides for g in finger_geoms(model, side)]
        objects = object_geoms(model, scene)
        model.geom_contype[:], model.geom_conaffinity[:] = 0, 0
        model.geom_contype[fingers], model.geom_conaffinity[objects] = 1, 1
        model.geom_margin[objects] = detection_distance
        self.model, self.min_distance, self.gain = model, min_distance, gain
        self.is_object = np.zeros(model.ngeom, dtype=bool)
        self.is_object[objects] = True
        self.hand_dofs = np.concatenate([i.dof_adr[leap.WRIST_DOF:] for i in scene.sides.values()])
        self._jac = np.zeros((3, model.nv))
        self.G, self.slack = np.zeros((0, model.nv)), np.zeros(0)

    def update(self, data: mujoco.MjData) -> None:
        model = self.model
        mujoco.mj_collision(model, data)
        n, contact = data.ncon, data.contact
        geoms, dist, pos, normal = contact.geom.copy(), contact.dist.copy(), contact.pos.copy(), contact.frame[:, :3]
        self.G = np.zeros((n, model.nv))
        for k in range(n):
            # The normal points from geom1 to geom2: along it, away from the object when the finger is geom2.
            finger, sign = (geoms[k, 1], 1.0) if self.is_object[geoms[k, 0]] else (geoms[k, 0], -1.0)
            mujoco.mj_jac(model, data, self._jac, None, pos[k], model.geom_bodyid[finger])
            self.G[k, self.hand_dofs] = -sign * (normal[k] @ self._jac[:, self.hand_dofs])
        self.slack = self.gain * (dist - self.min_distance)
        data.ncon = 0  # these contacts belong to the model copy, not to the scene


class HoldLimit(mink.Limit):
    """Hard limit: a finger may close at most `slack` of its gap and never go deeper into an object.
    Always feasible (v = 0 satisfies it), unlike demanding a push-out: a one-joint knuckle between two
    pieces or a finger at its joint limit often cannot move along the contact normal."""

    def __init__(self, contacts: FingerContacts):
        self.contacts = contacts

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        c = self.contacts
        return mink.Constraint(G=c.G, h=np.maximum(c.slack, 0.0) / dt) if len(c.slack) else mink.Constraint()


class PushOutTask(BaseTask):
    """Soft task: fingers inside an object (or nearer than `min_distance`) move out by `slack`."""

    def __init__(self, contacts: FingerContacts, cost: float):
        self.contacts, self.weight = contacts, np.sqrt(cost)

    def compute_qp_residual(self, configuration: mink.Configuration):
        c = self.contacts
        inside = c.slack < 0.0
        return self.weight * c.G[inside], self.weight * c.slack[inside], 0.0

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        W, e, _ = self.compute_qp_residual(configuration)
        return mink.Objective(W.T @ W, -(e @ W))


def finger_geoms(model: mujoco.MjModel, side: str) -> list[int]:
    """Colliding geoms of a side's fingers: every hand body but the palm."""
    prefix = leap.PREFIX[side]
    return [g for g in range(model.ngeom) if model.geom_contype[g]
            and (name := model.body(model.geom_bodyid[g]).name).startswith(prefix) and name != f"{prefix}palm"
            and any(name.endswith(b) for b in ("_bs", "_px", "_md", "_ds", "_mp"))]


def object_geoms(model: mujoco.MjModel, scene: Scene) -> list[int]:
    bodies = {scene.left.object_body_id, scene.right.object_body_id}
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and model.geom_contype[g]]


def set_objects(scene: Scene, qpos: np.ndarray, task: Task, frame: int) -> None:
    """Put both objects at their demonstration pose of `frame` (free-joint qpos: position, then w-x-y-z)."""
    for index, key in ((scene.left, "object"), (scene.right, "tool")):
        adr = index.object_qpos_adr
        qpos[adr: adr + 3] = task.trajectory[f"{key}_pos"][frame]
        qpos[adr + 3: adr + 7] = task.trajectory[f"{key}_quat"][frame]


def tip_targets(task: Task, side: str, frame: int, scale: float) -> np.ndarray:
    palm = task.trajectory[f"{side}_palm_pos"][frame]
    return palm + scale * (task.trajectory[f"{side}_fingertips"][frame] - palm)


class Retargeter:
    """Reusable IK problem for one scene (tasks with the same meshes can share it)."""

    def __init__(self, scene: Scene, config: RetargetConfig | None = None):
        self.scene, self.config = scene, config or RetargetConfig()
        cfg, model = self.config, scene.model
        self.configuration = mink.Configuration(model, scene.initial_qpos.copy())
        self.palm_tasks, self.tip_tasks = {}, {}
        for side, index in scene.sides.items():
            self.palm_tasks[side] = mink.FrameTask(int(index.palm_site_id), "site", cfg.palm_position_cost,
                                                   cfg.palm_orientation_cost)
            self.tip_tasks[side] = [mink.FrameTask(int(s), "site", cfg.tip_cost, 0.0) for s in index.tip_site_ids]
        cost = np.zeros(model.nv)
        for index in scene.sides.values():
            cost[index.dof_adr[: leap.WRIST_DOF]] = cfg.posture_cost / 10
            cost[index.dof_adr[leap.WRIST_DOF:]] = cfg.posture_cost
        self.posture = mink.PostureTask(model, cost=cost)
        self.posture.set_target(scene.initial_qpos)
        self.limits: list[mink.Limit] = [mink.ConfigurationLimit(model)]
        self.tasks = [self.posture, *self.palm_tasks.values(), *(t for ts in self.tip_tasks.values() for t in ts)]
        self.contacts = None
        if cfg.avoid_collisions:
            self.contacts = FingerContacts(scene, cfg.collision_detection_distance, cfg.collision_min_distance,
                                           cfg.collision_gain)
            self.limits.append(HoldLimit(self.contacts))
            self.tasks.append(PushOutTask(self.contacts, cfg.push_out_cost))

    def _set_targets(self, task: Task, frame: int) -> None:
        for side in self.scene.sides:
            pose = np.concatenate([task.trajectory[f"{side}_palm_quat"][frame], task.trajectory[f"{side}_palm_pos"][frame]])
            self.palm_tasks[side].set_target(mink.SE3(pose))
            for tip_task, target in zip(self.tip_tasks[side], tip_targets(task, side, frame, self.config.tip_scale),
                                        strict=True):
                tip_task.set_target(mink.SE3.from_translation(target))

    def _step(self) -> float:
        cfg, conf = self.config, self.configuration
        if self.contacts is not None:
            self.contacts.update(conf.data)
        velocity = mink.solve_ik(conf, self.tasks, 1.0, cfg.solver, damping=cfg.damping, limits=self.limits)
        conf.integrate_inplace(velocity, 1.0)
        return float(np.abs(velocity).max())

    def solve_frame(self, task: Task, frame: int, iterations: int) -> np.ndarray:
        qpos = self.configuration.data.qpos
        set_objects(self.scene, qpos, task, frame)
        self.configuration.update()
        self._set_targets(task, frame)
        for _ in range(iterations):
            if self._step() < self.config.step_tolerance:
                break
        return self.configuration.q

    def retarget(self, task: Task) -> RetargetResult:
        start, cfg, scene = time.perf_counter(), self.config, self.scene
        self.configuration.update(scene.initial_qpos.copy())
        n = task.num_frames
        solved = sorted({*range(0, n, max(1, cfg.frame_stride)), n - 1})
        qpos = np.stack([self.solve_frame(task, f, cfg.first_iterations if k == 0 else cfg.iterations)
                         for k, f in enumerate(solved)])
        frames = np.arange(n)
        joints = {}
        for side, index in scene.sides.items():
            joints[side] = np.stack([np.interp(frames, solved, qpos[:, a]) for a in index.qpos_adr], axis=-1)
        errors = frame_errors(scene, task, joints)
        return RetargetResult(task.task_id, scene.config.embodiment, joints, *errors,
                              time.perf_counter() - start)


def robot_qpos(scene: Scene, task: Task, joints: dict[str, np.ndarray], frame: int) -> np.ndarray:
    """Full scene qpos of a frame: retargeted robot joints, objects at their demonstration pose."""
    qpos = scene.initial_qpos.copy()
    for side, index in scene.sides.items():
        qpos[index.qpos_adr] = joints[side][frame]
    set_objects(scene, qpos, task, frame)
    return qpos


def frame_errors(scene: Scene, task: Task, joints: dict[str, np.ndarray]):
    """Palm position, palm rotation and fingertip errors per frame and side (forward kinematics)."""
    model, data = scene.model, mujoco.MjData(scene.model)
    n = task.num_frames
    pos = {s: np.zeros(n) for s in scene.sides}
    rot = {s: np.zeros(n) for s in scene.sides}
    tips = {s: np.zeros((n, len(leap.TIP_BODIES))) for s in scene.sides}
    quat = np.zeros(4)
    for f in range(n):
        data.qpos[:] = robot_qpos(scene, task, joints, f)
        mujoco.mj_kinematics(model, data)
        for side, index in scene.sides.items():
            tr = task.trajectory
            pos[side][f] = np.linalg.norm(data.site_xpos[index.palm_site_id] - tr[f"{side}_palm_pos"][f])
            mujoco.mju_mat2Quat(quat, data.site_xmat[index.palm_site_id])
            rot[side][f] = quat_distance(quat, tr[f"{side}_palm_quat"][f])
            tips[side][f] = np.linalg.norm(data.site_xpos[index.tip_site_ids] - tr[f"{side}_fingertips"][f], axis=-1)
    return pos, rot, tips


def retarget_task(scene: Scene, task: Task, config: RetargetConfig | None = None) -> RetargetResult:
    return Retargeter(scene, config).retarget(task)
