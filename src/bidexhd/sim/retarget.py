"""Retarget human hands to robot joints with mink (paper §4.2): LEAP joints from the fingertips, arm or
floating-wrist joints from the palm pose; one differential-IK QP per iteration for both sides together.

Per frame and side the QP holds a `FrameTask` on the palm site (the task's palm target pose), position-only
`FrameTask`s on the four tip sites (human fingertips, scaled about the palm target by `tip_scale`), a
`PostureTask` toward the open hand and `ConfigurationLimit`. Fingers and palm are kept out of both objects
(`FingerContacts`: a hard no-deeper limit plus a soft push-out task), the objects sitting, frozen, at their
demonstration pose. Frames are warm-started from the previous solution; the floating wrist is set in closed
form each frame and stuck arms are restarted from other seeds (see `floating_wrist`, `_reseed_arm`).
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
from bidexhd.sim.scene import PALM_DOWN, Scene
from bidexhd.sim.wrist_chart import IDENTITY, hinge_angles
from bidexhd.tasks.taskset import Task
from bidexhd.utils.rotations import quat_distance, quat_to_matrix


@dataclass(kw_only=True)
class RetargetConfig:
    tip_scale: float = 1.0
    """Tip targets = palm target + tip_scale × (human tip − palm target). LEAP is ~1.25× a human hand; on
    half the default set 1.0 / 1.1 / 1.2 / 1.25 leave the tips 0.9 / 1.2 / 2.2 / 2.6 cm (median) from the
    human tips and 0.9 / 0.6 / 0.3 / 0.3 cm from their own targets, 20-21 of 26 tasks valid at each: 1.0 keeps
    the contacts where the human made them."""
    palm_position_cost: float = 10.0
    """Weight of the palm position error (per metre)."""
    palm_orientation_cost: float = 3.0
    """Weight of the palm orientation error (per radian)."""
    tip_cost: float = 1.0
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
    """Keep fingers (and palm) out of the objects (`FingerContacts`)."""
    palm_avoids_collisions: bool = True
    """Also keep the palm out of the objects, by moving the wrist or arm (the palm target gives way)."""
    collision_min_distance: float = 0.0
    """Distance the fingers must keep from the objects (m); 0 allows touching."""
    collision_detection_distance: float = 0.01
    """Finger–object pairs closer than this (m) get an avoidance constraint."""
    collision_gain: float = 1.0
    """Share of the remaining finger–object gap an iteration may close, in (0, 1]."""
    push_out_cost: float = 10.0
    """Weight of moving penetrating fingers out of the objects (per metre), against `tip_cost`."""
    reseed_error: float = 0.02
    """Arm only: restart an arm's palm IK from other seeds when it still misses by this (m + 5 cm/rad)."""
    reseed_starts: int = 6
    """Random seeds per restart (besides the current joints and q = 0)."""
    reseed_iterations: int = 60
    """Palm-only IK iterations per seed."""
    max_reseeds: int = 20
    """Restarts per task at most: an unreachable target would otherwise restart every frame."""
    seed: int = 0
    """Seed of the restarts' random joint configurations."""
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
    """Hand–object contact rows of the current configuration, shared by `HoldLimit` and `PushOutTask`.

    Why not mink's CollisionAvoidanceLimit: it queries 60 finger geoms × up to 41 object pieces pair by pair
    and only holds geoms already inside. Here `mj_collision` runs on a model copy whose objects have a margin of
    `detection_distance`, and only its hand–object contacts are kept (every such pair collides in the scene). The
    copy's contype / conaffinity are left alone: MuJoCo 4.1 no longer honours them when changed after compilation
    (a copy with only fingers and objects enabled found 0 finger–object contacts where 4.0.1 found 7, and the
    retargeted hands ended up 2 cm inside the objects). Row k is the approach rate `G[k] @ v`
    of contact k; objects get no columns (they are frozen), finger rows only the hand joints' columns (a
    finger never holds the wrist or arm back: the palm target keeps priority), palm rows every robot
    joint. `slack[k] = gain × (distance − min_distance)` is the approach one step may take (< 0: inside).
    """

    def __init__(self, scene: Scene, detection_distance: float, min_distance: float, gain: float,
                 palm: bool = True):
        model = copy.copy(scene.model)  # the scene's own contact settings stay untouched
        fingers = [g for side in scene.sides for g in finger_geoms(model, side)]
        palms = [g for side in scene.sides for g in palm_geoms(model, side)] if palm else []
        objects = object_geoms(model, scene)
        model.geom_margin[objects] = detection_distance
        self.model, self.min_distance, self.gain = model, min_distance, gain
        self.is_object = np.zeros(model.ngeom, dtype=bool)
        self.is_object[objects] = True
        self.is_hand = np.zeros(model.ngeom, dtype=bool)
        self.is_hand[fingers + palms] = True
        hand_dofs = np.concatenate([i.dof_adr[leap.WRIST_DOF:] for i in scene.sides.values()])
        robot_dofs = np.concatenate([i.dof_adr for i in scene.sides.values()])
        self.columns = {g: robot_dofs for g in palms} | {g: hand_dofs for g in fingers}
        self._jac = np.zeros((3, model.nv))
        self.G, self.slack = np.zeros((0, model.nv)), np.zeros(0)

    def update(self, data: mujoco.MjData) -> None:
        model = self.model
        mujoco.mj_collision(model, data)
        contact = data.contact
        geoms = contact.geom[: data.ncon]
        hand_object = ((self.is_hand[geoms[:, 0]] & self.is_object[geoms[:, 1]])
                       | (self.is_object[geoms[:, 0]] & self.is_hand[geoms[:, 1]]))
        keep = np.flatnonzero(hand_object)
        n, geoms = len(keep), geoms[keep].copy()
        dist, pos, normal = contact.dist[keep].copy(), contact.pos[keep].copy(), contact.frame[keep, :3].copy()
        self.G = np.zeros((n, model.nv))
        for k in range(n):
            # The normal points from geom1 to geom2: along it, away from the object when the finger is geom2.
            finger, sign = (geoms[k, 1], 1.0) if self.is_object[geoms[k, 0]] else (geoms[k, 0], -1.0)
            mujoco.mj_jac(model, data, self._jac, None, pos[k], model.geom_bodyid[finger])
            cols = self.columns[finger]
            self.G[k, cols] = -sign * (normal[k] @ self._jac[:, cols])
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
        self.contacts, self.weight = contacts, cost

    def compute_qp_residual(self, configuration: mink.Configuration):
        inside = self.contacts.slack < 0.0
        return self.weight * self.contacts.G[inside], self.weight * self.contacts.slack[inside], 0.0

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        W, e, _ = self.compute_qp_residual(configuration)
        return mink.Objective(W.T @ W, -(e @ W))


def finger_geoms(model: mujoco.MjModel, side: str) -> list[int]:
    """Colliding geoms of a side's fingers: every hand body but the palm."""
    prefix = leap.PREFIX[side]
    return [g for g in range(model.ngeom) if model.geom_contype[g]
            and (name := model.body(model.geom_bodyid[g]).name).startswith(prefix) and name != f"{prefix}palm"
            and any(name.endswith(b) for b in ("_bs", "_px", "_md", "_ds", "_mp"))]


def palm_geoms(model: mujoco.MjModel, side: str) -> list[int]:
    palm = model.body(f"{leap.PREFIX[side]}palm").id
    return [g for g in range(model.ngeom) if model.geom_contype[g] and model.geom_bodyid[g] == palm]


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


def floating_wrist(scene: Scene, side: str, palm_pos: np.ndarray, palm_quat: np.ndarray,
                   previous: np.ndarray, chart: np.ndarray = IDENTITY) -> np.ndarray:
    """Closed-form wrist joints of the floating embodiment for a palm pose: the wrist body sits at the
    q = 0 palm centre, so the slides are the palm offset and the hinges (x, then y, then z, intrinsic, about the
    chart's axes: `wrist_chart.py`) the Euler angles of R_palm · PALM_DOWNᵀ. Of the two Euler solutions, the one
    nearest `previous`.

    Why: hinges limited to ±π trap differential IK at a limit when a hand turns past it (inspect tasks
    turn the tool by up to 180°, leaving 60° errors); the other solution is the same rotation within
    limits, at the price of a jump of the virtual wrist's joints."""
    slides, branches = floating_wrist_branches(scene, side, palm_pos[None], quat_to_matrix(palm_quat)[None], chart)
    return np.concatenate([slides[0], nearest_branch(branches[0], previous)])


def floating_wrist_branches(scene: Scene, side: str, palm_pos: np.ndarray, palm_mat: np.ndarray,
                            chart: np.ndarray = IDENTITY) -> tuple[np.ndarray, np.ndarray]:
    """`floating_wrist` for many palm poses at once, before the branch choice: the slides (T, 3) and both hinge
    solutions (T, 2, 3), within the joint ranges, for palm positions (T, 3) and rotation matrices (T, 3, 3)."""
    start = scene.model.body(f"{leap.PREFIX[side]}wrist").pos
    limit = leap.WRIST_HINGE_RANGE
    branches = np.clip(hinge_angles(palm_mat @ PALM_DOWN.T, chart), -limit, limit)
    return np.clip(palm_pos - start, -leap.WRIST_SLIDE_RANGE, leap.WRIST_SLIDE_RANGE), branches


def nearest_branch(branches: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Of a wrist's two hinge solutions (2, 3), the one nearest the hinges of `previous` (6 wrist joints)."""
    return branches[np.argmin(np.abs(branches - previous[3:]).sum(axis=1))]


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
                                           cfg.collision_gain, cfg.palm_avoids_collisions)
            self.limits.append(HoldLimit(self.contacts))
            self.tasks.append(PushOutTask(self.contacts, cfg.push_out_cost))

    def _set_targets(self, task: Task, frame: int) -> None:
        for side in self.scene.sides:
            tr = task.trajectory
            self.palm_tasks[side].set_target(mink.SE3(np.concatenate([tr[f"{side}_palm_quat"][frame],
                                                                      tr[f"{side}_palm_pos"][frame]])))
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
        if self.scene.config.embodiment == "floating":
            for side, index in self.scene.sides.items():
                adr = index.qpos_adr[: leap.WRIST_DOF]
                qpos[adr] = floating_wrist(self.scene, side, task.trajectory[f"{side}_palm_pos"][frame],
                                           task.trajectory[f"{side}_palm_quat"][frame], qpos[adr])
        self.configuration.update()
        self._set_targets(task, frame)
        self._iterate(iterations)
        # Restarts are spent on the first frame and the tracked segment, where the palm pose matters.
        if self.scene.config.embodiment == "arm" and (frame == 0 or frame >= task.reference):
            stuck = [s for s in self.scene.sides if self._palm_miss(s) > self.config.reseed_error]
            for side in stuck if self.reseeds_left > 0 else []:
                self.reseeds_left -= 1
                self._reseed_arm(side)
            if stuck:
                self._iterate(iterations)
        return self.configuration.q

    def _iterate(self, iterations: int) -> None:
        for _ in range(iterations):
            if self._step() < self.config.step_tolerance:
                break

    def _palm_miss(self, side: str) -> float:
        """Palm error as one number: metres plus 5 cm per radian."""
        error = self.palm_tasks[side].compute_error(self.configuration)
        return float(np.linalg.norm(error[:3]) + 0.05 * np.linalg.norm(error[3:]))

    def _reseed_arm(self, side: str) -> None:
        """Palm-only IK for one arm from its current joints, q = 0 and random seeds; keep the best.

        Why: from a poor start an arm joint runs into its limit (joint 6 at ±2π, joint 2 at 2.27 rad) and
        warm-started IK never leaves; a restart finds another branch. The arm's joints may jump there."""
        cfg, conf, index = self.config, self.configuration, self.scene.sides[side]
        adr, (low, high) = index.qpos_adr[: leap.WRIST_DOF], index.ctrl_range[: leap.WRIST_DOF].T
        randoms = self.rng.uniform(0.9 * low, 0.9 * high, (cfg.reseed_starts, len(adr)))
        seeds = [conf.q[adr], np.zeros(len(adr)), *randoms]
        best, best_q = np.inf, seeds[0]
        for seed in seeds:
            q = conf.q
            q[adr] = seed
            conf.update(q)
            for _ in range(cfg.reseed_iterations):
                velocity = mink.solve_ik(conf, [self.palm_tasks[side]], 1.0, cfg.solver, damping=cfg.damping,
                                         limits=self.limits[:1])
                conf.integrate_inplace(velocity, 1.0)
            if (miss := self._palm_miss(side)) < best:
                best, best_q = miss, conf.q[adr]
        q = conf.q
        q[adr] = best_q
        conf.update(q)

    def retarget(self, task: Task) -> RetargetResult:
        start, cfg, scene = time.perf_counter(), self.config, self.scene
        self.configuration.update(scene.initial_qpos.copy())
        self.rng, self.reseeds_left = np.random.default_rng(cfg.seed), cfg.max_reseeds
        qpos = np.stack([self.solve_frame(task, f, cfg.first_iterations if f == 0 else cfg.iterations)
                         for f in range(task.num_frames)])
        joints = {side: qpos[:, index.qpos_adr] for side, index in scene.sides.items()}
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
    model, data, n, quat, tr = scene.model, mujoco.MjData(scene.model), task.num_frames, np.zeros(4), task.trajectory
    pos, rot = ({s: np.zeros(n) for s in scene.sides} for _ in range(2))
    tips = {s: np.zeros((n, len(leap.TIP_BODIES))) for s in scene.sides}
    for f in range(n):
        data.qpos[:] = robot_qpos(scene, task, joints, f)
        mujoco.mj_kinematics(model, data)
        for side, index in scene.sides.items():
            pos[side][f] = np.linalg.norm(data.site_xpos[index.palm_site_id] - tr[f"{side}_palm_pos"][f])
            mujoco.mju_mat2Quat(quat, data.site_xmat[index.palm_site_id])
            rot[side][f] = quat_distance(quat, tr[f"{side}_palm_quat"][f])
            tips[side][f] = np.linalg.norm(data.site_xpos[index.tip_site_ids] - tr[f"{side}_fingertips"][f], axis=-1)
    return pos, rot, tips


def retarget_task(scene: Scene, task: Task, config: RetargetConfig | None = None) -> RetargetResult:
    """Joint trajectories of both sides for every frame of `task` in `scene`."""
    return Retargeter(scene, config).retarget(task)
