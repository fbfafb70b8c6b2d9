"""Reference hand trajectories for the simulator's episode, from the mink retargeting (residual control).

The retargeting (`retarget.py`) solves the robot joints in the *human's* room: objects where the human found them.
The simulator starts every object at the paper's fixed pose instead, so a reference for the episode is rebuilt
around the object's simulated start pose S, per side:

1. **approach**: from the episode's initial hand pose, through a point `approach_clearance` above the pre-grasp,
   down to the human's first retargeted palm pose relative to the object, placed on S (fingers open, then
   moving to the retargeted fingers);
2. **grasp**: the human's own motion relative to the object from the first frame to the reference frame, placed
   on S (the object is taken as standing still at S), then `grip_steps` in which the flexion joints close by
   `grip_squeeze` past the retargeted fingers (position-controlled fingers at the surface squeeze nothing);
3. **carry**: the grasped object moved from S to the reference pose x̂_0 (position lerp, rotation slerp), the
   palm rigidly attached to it: at its end the palm is exactly the retargeted palm of the reference frame;
4. **track**: the retargeted joints of the tracked segment, at the tracking clock (f control steps per demo frame,
   linearly interpolated), fingers still squeezed.

With `grasp_approach="preshape"` steps 1–2 instead end the approach at a pre-grasp (the grasp at frame g backed off
from the object, fingers opened), move straight onto the grasp and close every finger at once; `clear_table` first
turns the placed grasp about the object's centre until the hand clears the table (sim/table_clearance.py).

Stage 1 plays 1–3, stage 2 plays 4 from the stage switch. Everything is at the control rate and smoothed: a
zero-phase Gaussian, then a limiter that bounds each joint's change per control step and the change of that
change (no frame-to-frame jumps; the floating wrist's Euler branch switches become bounded turns). A task whose
reference cannot be built (retargeting failure, NaN, palms missing their targets in the tracked segment) is
flagged with the reason and carries empty arrays, never NaN or a partial reference. Results are cached on disk by
task content, scene and config, like the convex pieces.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation, Slerp

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.grasp_search import EpisodePaths, GraspAdjust, GraspSearchConfig, search_grasps
from bidexhd.sim.retarget import RetargetConfig, Retargeter, floating_wrist
from bidexhd.sim.scene import Scene
from bidexhd.sim.servo_lead import commanded, servo_lags
from bidexhd.sim.stages import tracking_frequency
from bidexhd.sim.table_clearance import TableClearance, clearing_offset, tilts
from bidexhd.sim.wrist_chart import choose_chart, hinge_rotation, identity_charts, with_charts
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.cache import atomic_savez, cache_dir, digest
from bidexhd.utils.rotations import matrix_to_quat, quat_distance, quat_to_matrix

VERSION = 5  # 5: the squeeze ramps once to grip_squeeze (before: its steps summed, ~4.5 × grip_squeeze in stage 1)
SIDE_JOINTS = leap.SIDE_DOF
# Flexion joints of the LEAP hand (positive = closing); the abduction ("rot") joints are not squeezed.
FLEXION = np.array([j for j, name in enumerate(leap.HAND_JOINTS) if not name.endswith("_rot")
                    and name != "th_cmc"]) + leap.WRIST_DOF


@dataclass(kw_only=True)
class ReferenceConfig:
    approach_speed: float = 0.4
    """m/s: palm speed of the approach (minimum-jerk profile; the peak is 1.9× this)."""
    approach_turn_speed: float = 3.0
    """rad/s: palm turning speed of the approach."""
    approach_clearance: float = 0.06
    """m: the approach passes this far above the pre-grasp before descending onto it."""
    descend_seconds: float = 0.4
    """Duration of the descent from the clearance point onto the pre-grasp."""
    grip_squeeze: float = 0.15
    """rad: flexion joints close this far past the retargeted fingers from the grasp on."""
    grip_steps: int = 10
    """Control steps over which the squeeze ramps in, at the end of the grasp."""
    carry_speed: float = 0.2
    """m/s: object speed of the carry from its start pose to x̂_0."""
    carry_turn_speed: float = 1.0
    """rad/s: object turning speed of the carry."""
    smoothing_sigma: float = 1.0
    """Control steps: σ of the zero-phase Gaussian applied before the limiter (removes frame jitter)."""
    max_velocity: tuple[float, float, float] = (0.05, 0.4, 0.25)
    """Largest change per control step of a wrist slide (m), a wrist hinge or arm joint (rad), a finger (rad)."""
    max_acceleration: tuple[float, float, float] = (0.02, 0.1, 0.08)
    """Largest change of that change per control step, in the same order."""
    palm_position_tolerance: float = 0.03
    """m: a tracked frame misses when the reference palm is this far from the palm target (replay validation)."""
    palm_rotation_tolerance: float = 0.5
    """rad: or turned this far from it."""
    palm_miss_share: float = 0.25
    """Largest share of tracked frames that may miss; above it the reference is flagged unusable. Looser than
    replay validation's 5 %: near the floating wrist's Euler singularity (inspect tasks turn the tool by up to
    180°) the bounded hinge rates leave the palm turned off its target for a few frames (BENCHMARKS.md)."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """The retargeting the reference is built from."""
    grasp_search: GraspSearchConfig = field(default_factory=GraspSearchConfig)
    """Off by default: each side's placed grasp as the human's. On: the palm offset and closure that best hold the
    object when stage 1 is replayed physically (sim/grasp_search.py)."""
    wrist_chart: bool = False
    """Floating wrist: turn each side's hinge axes so that the episode's palm rotations stay away from gimbal lock
    (sim/wrist_chart.py); the env's physics then uses the same axes. False: the world-aligned axes everywhere."""
    chart_keep_margin: float = 0.6
    """rad: the world-aligned chart is kept where every palm rotation of the episode stays this far from its lock."""
    servo_lead: float = 0.0
    """Fraction of each joint's servo lag by which the commanded reference leads its pose (sim/servo_lead.py): the
    env's residual targets and the grasp search's replays play the commanded rows. 0: the poses themselves."""
    grasp_approach: Literal["human", "preshape"] = "human"
    """How the hand reaches its grasp. "human": the human's own motion relative to the object (frames 0 … g).
    "preshape": the grasp's palm pose backed off `preshape_standoff` from the object's centre with the flexion
    joints opened by `preshape_opening`, then straight in, then every finger closes at once (the human's motion
    sweeps the larger LEAP hand into the objects and knocks them over before any grasp: BENCHMARKS.md, session 14)."""
    preshape_standoff: float = 0.05
    """m: the pre-grasp palm stands this far back from the grasp, on the line from the object's centre."""
    preshape_opening: float = 0.5
    """rad: the pre-grasp's flexion joints are the grasp's opened by this (within their range)."""
    insert_seconds: float = 0.5
    """Duration of the straight move from the pre-grasp onto the grasp (fingers still open)."""
    close_seconds: float = 0.4
    """Duration of the fingers' closing from the pre-shape onto the grasp's fingers (minimum jerk)."""
    clear_table: bool = False
    """Turn each placed grasp about its object's centre until the hand clears the table (sim/table_clearance.py):
    most placed grasps put a hand geom into the table top. The grasp search, when on, starts from the turned grasp."""
    table_margin: float = 0.005
    """m: the clearance every hand geom keeps above the table at the grasp (closed, and pre-shaped if so)."""
    max_tilt: float = 1.5708
    """rad: the largest turn tried (6 tilt angles up to it, about 12 horizontal axes each)."""


@dataclass
class ReferenceHands:
    """A task's reference joints, both sides: arrays (T, 2, 22), side 0 left, 1 right, joints in
    `SideIndex.qpos_adr` order. Empty arrays when `valid` is False."""

    task_id: str
    embodiment: str
    stage1: np.ndarray
    """Approach, grasp and carry, one row per control step from the reset (row 0: the initial pose)."""
    track: np.ndarray
    """The tracked segment, one row per control step after the stage switch (row 0: the switch)."""
    segments: dict[str, list[int]]
    """[start, stop) rows of stage1 per segment: approach, grasp, carry."""
    valid: bool
    reason: str = ""
    palm_error: dict[str, float] = field(default_factory=dict)
    """Over the tracked segment: median and max palm position (m) and rotation (rad) error, share missing."""
    wrist_chart: np.ndarray = field(default_factory=identity_charts)
    """(2, 3, 3): each side's hinge axes (columns), which the joints' wrist hinges are angles about."""
    grasp: dict = field(default_factory=dict)
    """With the grasp search: per side the human grasp's replay cost, the chosen grasp's, and its change; and
    "fallback", the reason, where the searched grasp's reference failed its checks and the human grasp's passed."""


def _pose(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = mat, pos
    return out


def _object_pose(task: Task, side: str, frame: int) -> np.ndarray:
    key = leap.HANDED_OBJECT[side]
    return _pose(task.trajectory[f"{key}_pos"][frame], quat_to_matrix(task.trajectory[f"{key}_quat"][frame]))


def _start_pose(scene: Scene, side: str) -> np.ndarray:
    adr = scene.sides[side].object_qpos_adr
    return _pose(scene.initial_qpos[adr:adr + 3], quat_to_matrix(scene.initial_qpos[adr + 3:adr + 7]))


class _WristSolver:
    """Wrist (floating: closed form) or arm (palm-only differential IK, warm-started) joints for a palm pose."""

    def __init__(self, scene: Scene, retargeter: Retargeter, charts: np.ndarray | None = None):
        self.charts = identity_charts() if charts is None else charts
        self.scene = replace(scene, model=with_charts(scene.model, self.charts))
        self.retargeter = retargeter
        self.data = mujoco.MjData(self.scene.model)
        self._retargeted = (scene.model, mujoco.MjData(scene.model))

    def solve(self, side: str, palm: np.ndarray, previous: np.ndarray) -> np.ndarray:
        quat = matrix_to_quat(palm[:3, :3])
        if self.scene.config.embodiment == "floating":
            wrist = floating_wrist(self.scene, side, palm[:3, 3], quat, previous, self.charts[leap.SIDES.index(side)])
            return _unwrap(wrist, previous)
        import mink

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
        return _pose(data.site_xpos[index.palm_site_id].copy(), data.site_xmat[index.palm_site_id].reshape(3, 3).copy())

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


def _min_jerk(steps: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, steps + 1)[1:]
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _pose_path(start: np.ndarray, end: np.ndarray, speed: float, turn_speed: float, dt: float,
               min_steps: int = 1) -> list[np.ndarray]:
    """Poses from `start` (excluded) to `end` (included) with a minimum-jerk profile whose mean speeds are at most
    `speed` (m/s) and `turn_speed` (rad/s)."""
    distance = np.linalg.norm(end[:3, 3] - start[:3, 3])
    rotations = Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]]))
    angle = (rotations[0].inv() * rotations[1]).magnitude()
    steps = max(min_steps, math.ceil(max(distance / speed, angle / turn_speed) / dt))
    slerp = Slerp([0.0, 1.0], rotations)
    return [_pose(start[:3, 3] + s * (end[:3, 3] - start[:3, 3]), slerp(s).as_matrix()) for s in _min_jerk(steps)]


def _joint_limits(scene: Scene) -> np.ndarray:
    return np.stack([scene.sides[s].ctrl_range for s in leap.SIDES])  # (2, 22, 2)


def _bounds(config: ReferenceConfig, embodiment: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint (22,) velocity and acceleration bounds per control step."""
    slide, hinge, finger = range(3)
    kinds = ([slide] * 3 + [hinge] * 3) if embodiment == "floating" else [hinge] * leap.WRIST_DOF
    kinds += [finger] * leap.HAND_DOF
    return np.array([config.max_velocity[k] for k in kinds]), np.array([config.max_acceleration[k] for k in kinds])


def limit_rates(values: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """Follow `values` (T, J) from its first row with |Δ| ≤ max_velocity and |Δ²| ≤ max_acceleration per step,
    braking ahead so as not to overshoot: a step v toward a target d away is allowed while the stopping distance
    v + (v − a) + … ≈ v (v / a + 1) / 2 stays within d, i.e. v ≤ a (√(1 + 8 d / a) − 1) / 2."""
    out = np.empty_like(values)
    out[0], x, v = values[0], values[0].copy(), np.zeros(values.shape[1])
    a = max_acceleration
    for t in range(1, len(values)):
        error = values[t] - x
        braking = a * (np.sqrt(1.0 + 8.0 * np.abs(error) / a) - 1.0) / 2.0
        wanted = np.sign(error) * np.minimum(np.minimum(max_velocity, braking), np.abs(error))
        v = np.clip(wanted, v - a, v + a)
        x = x + v
        out[t] = x
    return out


def _resample(values: np.ndarray, f: int) -> np.ndarray:
    """Demo-rate rows (n, ...) to the tracking clock: row k at demo time k / f, linearly interpolated."""
    times = np.arange((len(values) - 1) * f + 1) / f
    low = np.floor(times).astype(int)
    high = np.minimum(low + 1, len(values) - 1)
    w = (times - low).reshape(-1, *([1] * (values.ndim - 1)))
    return (1 - w) * values[low] + w * values[high]


def carry_object_path(scene: Scene, task: Task, side: str, config: ReferenceConfig, rows: int) -> np.ndarray:
    """(rows, 3): where one side's object is meant to be at each stage-1 row: its start pose until the carry, then
    the carry's path to x̂_0, which ends on the last row (the carry closes every side's stage 1)."""
    start = _start_pose(scene, side)
    carried = _pose_path(start, _object_pose(task, side, task.reference), config.carry_speed,
                         config.carry_turn_speed, scene.config.control_dt)
    return np.stack([start[:3, 3]] * max(0, rows - len(carried)) + [c[:3, 3] for c in carried])[-rows:]


def _side_reference(scene: Scene, task: Task, side: str, joints: np.ndarray, solver: _WristSolver, f: int,
                    squeeze: np.ndarray, config: ReferenceConfig,
                    adjust: GraspAdjust) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """One side's (stage-1 rows, (approach end, grasp end), tracked rows), unsmoothed; see the module doc.
    `adjust` moves the palm rigidly in its own frame from the grasp on and closes the flexion joints further."""
    dt, g = scene.config.control_dt, task.reference
    start = _start_pose(scene, side)
    squeeze = squeeze + adjust.closure * (squeeze > 0)
    # the human's palm relative to the object, frames 0..g, placed on the object's simulated start pose
    relative = [np.linalg.inv(_object_pose(task, side, k)) @ solver.retargeted_palm(side, joints[k]) @ adjust.offset
                for k in range(g + 1)]
    placed = [start @ r for r in relative]
    initial = scene.initial_qpos[scene.sides[side].qpos_adr].copy()
    rows = [initial]

    def add_poses(poses, fingers):
        for pose, hand in zip(poses, fingers, strict=True):
            rows.append(np.concatenate([solver.solve(side, pose, rows[-1][: leap.WRIST_DOF]), hand]))

    preshape = config.grasp_approach == "preshape"
    if preshape:
        open_hand = _preshaped(scene, side, joints[g, leap.WRIST_DOF:], config)
        first, first_hand = _pregrasp(task, side, start, placed[g], config.preshape_standoff), open_hand
    else:
        first, first_hand = placed[0], joints[0, leap.WRIST_DOF:]
    above = first.copy()
    above[2, 3] += config.approach_clearance
    path = _pose_path(solver.palm(side, initial), above, config.approach_speed, config.approach_turn_speed, dt)
    add_poses(path, [initial[leap.WRIST_DOF:]] * len(path))
    descent = _pose_path(above, first, config.approach_speed, config.approach_turn_speed, dt,
                         min_steps=round(config.descend_seconds / dt))
    blend = _min_jerk(len(descent))[:, None]
    add_poses(descent, (1 - blend) * initial[leap.WRIST_DOF:] + blend * first_hand)
    approach_end = len(rows)
    if preshape:
        insert = _pose_path(first, placed[g], config.approach_speed, config.approach_turn_speed, dt,
                            min_steps=round(config.insert_seconds / dt))
        add_poses(insert, [open_hand] * len(insert))
        close = _min_jerk(max(1, round(config.close_seconds / dt)))[:, None]
        add_poses([placed[g]] * len(close), (1 - close) * open_hand + close * joints[g, leap.WRIST_DOF:])
    else:
        grasp_frames = _resample(np.stack(placed), f)
        poses = [_pose(p[:3, 3], Rotation.from_matrix(p[:3, :3]).as_matrix()) for p in grasp_frames]  # orthonormal
        add_poses(poses, _resample(joints[: g + 1, leap.WRIST_DOF:], f))
    closed = rows[-1]
    rows.extend(closed + r * squeeze for r in _min_jerk(config.grip_steps)[:, None])
    grasp_end = len(rows)
    carried = _pose_path(start, _object_pose(task, side, g), config.carry_speed, config.carry_turn_speed, dt)
    add_poses([c @ relative[-1] for c in carried], [rows[-1][leap.WRIST_DOF:]] * len(carried))
    tracked = joints[g: task.end + 1].copy()
    previous = rows[-1][: leap.WRIST_DOF]
    for k in range(len(tracked)):  # keep the wrist branch continuous with the carry
        palm = solver.retargeted_palm(side, tracked[k]) @ adjust.offset
        tracked[k, : leap.WRIST_DOF] = previous = solver.solve(side, palm, previous)
    tracked[:, leap.WRIST_DOF:] += squeeze[leap.WRIST_DOF:]
    return np.stack(rows), (approach_end, grasp_end), _resample(tracked, f)


def build_reference(scene: Scene, task: Task, config: ReferenceConfig | None = None) -> ReferenceHands:
    """The reference of one task in `scene` (uncached; see `reference_hands`)."""
    config = config or ReferenceConfig()
    embodiment = scene.config.embodiment
    try:
        retargeter = Retargeter(scene, config.retarget)
        joints = retargeter.retarget(task).joints
    except Exception as error:  # the QP solver or mink can fail on degenerate targets
        return _failed(task, embodiment, f"retargeting failed: {error}")
    if not all(np.isfinite(joints[s]).all() for s in leap.SIDES):
        return _failed(task, embodiment, "retargeting gave NaN or inf joints")
    f = tracking_frequency(1.0 / scene.config.control_dt, task.fps)
    solver = wrist_solver(scene, task, joints, retargeter, f, config)
    scene = solver.scene  # the grasp search replays on the charted physics
    human = {s: GraspAdjust() for s in leap.SIDES}
    start, table = _table_cleared(scene, task, joints, solver, config) if config.clear_table else (human, {})

    def build(adjusts: dict[str, GraspAdjust]) -> ReferenceHands:
        return _assemble(scene, task, joints, solver, f, config, adjusts)

    def checked(adjusts: dict[str, GraspAdjust]) -> ReferenceHands:
        reference = build(adjusts)
        if not np.isfinite(np.concatenate([reference.stage1, reference.track])).all():
            return _failed(task, embodiment, "the reference has NaN or inf joints")
        reference.palm_error = palm_errors(solver, task, reference.track, f, config, adjusts)
        if reference.palm_error["share_missing"] > config.palm_miss_share:
            return _failed(task, embodiment, f"reference palms miss their targets in "
                           f"{100 * reference.palm_error['share_missing']:.0f} % of tracked frames",
                           reference.palm_error)
        return reference

    grasp = {"table": table} if table else {}
    choices = [("the grasp turned clear of the table", start)] if config.clear_table else []
    if config.grasp_search.enabled:
        lags, dt = servo_lags(scene), scene.config.control_dt

        def commands(adjusts: dict[str, GraspAdjust]) -> tuple[np.ndarray, np.ndarray]:
            return tuple(commanded(rows, lags, dt, config.servo_lead) for rows in _rows(build(adjusts)))

        towards = _towards_objects(task, joints, solver) if config.grasp_search.reach > 0 else None
        searched, summary = search_grasps(scene, commands, episode_paths(scene, task, config), config.grasp_search,
                                          towards, start=start)
        grasp.update(summary)
        choices.insert(0, ("the searched grasp", searched))
    choices.append(("the human grasp", human))
    # the offset palms may leave the wrist's reach: fall back to the next choice whose reference passes its checks
    reference = checked(choices[0][1])
    for name, adjusts in choices[1:]:
        if reference.valid:
            break
        fallback = checked(adjusts)
        if fallback.valid:
            grasp["fallback"] = f"{choices[0][0]} failed the check ({reference.reason}): {name} kept"
            reference = fallback
    reference.grasp = grasp
    return reference


def wrist_solver(scene: Scene, task: Task, joints: dict[str, np.ndarray], retargeter: Retargeter, f: int,
                 config: ReferenceConfig) -> _WristSolver:
    """The wrist solver of a task's reference: on its episode's charts (floating wrist, `wrist_chart`), else on
    the world-aligned hinge axes."""
    solver = _WristSolver(scene, retargeter)
    if scene.config.embodiment != "floating" or not config.wrist_chart:
        return solver
    human = {s: GraspAdjust() for s in leap.SIDES}
    return _WristSolver(scene, retargeter, _episode_charts(scene, task, joints, solver, f, config, human))


def _episode_charts(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: _WristSolver, f: int,
                    config: ReferenceConfig, human: dict[str, GraspAdjust]) -> np.ndarray:
    """(2, 3, 3): each side's chart, from the hinge rotations of the human grasp's reference on the world-aligned
    chart (a searched grasp turns the palm by a few tenths of a radian, within the chart's margin)."""
    squeeze = np.zeros(SIDE_JOINTS)
    charts = []
    for side in leap.SIDES:
        stage1, _, track = _side_reference(scene, task, side, joints[side], solver, f, squeeze, config, human[side])
        charts.append(choose_chart(solver.hinge_rotations(side, np.concatenate([stage1, track])),
                                   config.chart_keep_margin))
    return np.stack(charts)


def placed_palm(scene: Scene, task: Task, side: str, joints: np.ndarray, solver: _WristSolver) -> np.ndarray:
    """The human's palm relative to the object at the reference frame g, put on the object's simulated start pose
    (the placed grasp, before any adjust); `joints`: the side's retargeted joints."""
    g = task.reference
    relative = np.linalg.inv(_object_pose(task, side, g)) @ solver.retargeted_palm(side, joints[g])
    return _start_pose(scene, side) @ relative


def _centre(task: Task, side: str, object_pose: np.ndarray) -> np.ndarray:
    """(3,): the world position of a side's object's geometric centre with the object at `object_pose`."""
    return (object_pose @ np.append(task.centres[f"{leap.HANDED_OBJECT[side]}_geometric_centre"], 1.0))[:3]


def _preshaped(scene: Scene, side: str, hand: np.ndarray, config: ReferenceConfig) -> np.ndarray:
    """The grasp's 16 finger joints with the flexion joints opened by `preshape_opening`, within their range."""
    low = scene.sides[side].ctrl_range[leap.WRIST_DOF:, 0]
    opening = np.zeros(leap.HAND_DOF)
    opening[FLEXION - leap.WRIST_DOF] = config.preshape_opening
    return np.maximum(hand - opening, np.minimum(low, hand))


def _table_cleared(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: _WristSolver,
                   config: ReferenceConfig) -> tuple[dict[str, GraspAdjust], dict]:
    """Per side, the palm offset that turns the placed grasp clear of the table (sim/table_clearance.py), and a
    summary per side."""
    g, rotations = task.reference, tilts(6, config.max_tilt, 12)
    adjusts, summary = {}, {}
    for side in leap.SIDES:
        grasp = joints[side][g, leap.WRIST_DOF:]
        squeezed = grasp.copy()
        squeezed[FLEXION - leap.WRIST_DOF] += config.grip_squeeze
        hands = [squeezed] + ([_preshaped(scene, side, grasp, config)] if config.grasp_approach == "preshape" else [])
        previous = joints[side][g, : leap.WRIST_DOF]
        offset, summary[side] = clearing_offset(
            TableClearance(solver.scene, side), lambda pose, s=side, q=previous: solver.solve(s, pose, q),
            placed_palm(scene, task, side, joints[side], solver), hands, _centre(task, side, _start_pose(scene, side)),
            config.table_margin, rotations)
        adjusts[side] = GraspAdjust(offset)
    return adjusts, summary


def _pregrasp(task: Task, side: str, start: np.ndarray, grasp: np.ndarray, standoff: float) -> np.ndarray:
    """The grasp's palm pose moved `standoff` back along the line from the object's centre (object at `start`)."""
    away = grasp[:3, 3] - _centre(task, side, start)
    out = grasp.copy()
    out[:3, 3] += standoff * away / max(np.linalg.norm(away), 1e-9)
    return out


def _towards_objects(task: Task, joints: dict[str, np.ndarray], solver: _WristSolver) -> dict[str, np.ndarray]:
    """Per side, the unit vector in the human palm's frame (reference frame) to its object's geometric centre."""
    out = {}
    for side in leap.SIDES:
        palm = solver.retargeted_palm(side, joints[side][task.reference])
        centre = _centre(task, side, _object_pose(task, side, task.reference))
        local = (np.linalg.inv(palm) @ np.append(centre, 1.0))[:3]
        out[side] = local / max(np.linalg.norm(local), 1e-9)
    return out


def _rows(reference: ReferenceHands) -> tuple[np.ndarray, np.ndarray]:
    return reference.stage1, reference.track


def episode_paths(scene: Scene, task: Task, config: ReferenceConfig) -> EpisodePaths:
    """Where the episode wants each side's object: the carry path, then the tracked demonstration."""
    keys = [leap.HANDED_OBJECT[s] for s in leap.SIDES]

    def carry(rows: int) -> np.ndarray:
        return np.stack([carry_object_path(scene, task, s, config, rows) for s in leap.SIDES], axis=1)

    return EpisodePaths(carry, np.stack([task.tracked(f"{k}_pos") for k in keys], axis=1),
                        np.stack([task.trajectory[f"{k}_pos"][task.reference] for k in keys]),
                        tracking_frequency(1.0 / scene.config.control_dt, task.fps))


def _assemble(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: _WristSolver, f: int,
              config: ReferenceConfig, adjusts: dict[str, GraspAdjust]) -> ReferenceHands:
    """Both sides' smoothed reference from the retargeted joints, each side's grasp adjusted."""
    squeeze = np.zeros(SIDE_JOINTS)
    squeeze[FLEXION] = config.grip_squeeze
    stage1, track, segments = {}, {}, {}
    for side in leap.SIDES:
        stage1[side], segments[side], track[side] = _side_reference(scene, task, side, joints[side], solver, f,
                                                                    squeeze, config, adjusts[side])
    # both sides share the stage-1 clock: pad the shorter approach with its first rows' pose
    length1 = max(len(stage1[s]) for s in leap.SIDES)
    for side in leap.SIDES:
        pad = length1 - len(stage1[side])
        if pad:
            stage1[side] = np.concatenate([np.repeat(stage1[side][:1], pad, 0), stage1[side]])
            segments[side] = (segments[side][0] + pad, segments[side][1] + pad)
    approach_end = max(s[0] for s in segments.values())
    grasp_end = max(s[1] for s in segments.values())
    whole = np.concatenate([np.stack([stage1[s] for s in leap.SIDES], 1), np.stack([track[s] for s in leap.SIDES], 1)])
    whole = _smooth(whole, scene, config)
    return ReferenceHands(task.task_id, scene.config.embodiment, whole[:length1], whole[length1:],
                          {"approach": [0, approach_end], "grasp": [approach_end, grasp_end],
                           "carry": [grasp_end, length1]}, True, wrist_chart=solver.charts.copy())


def _smooth(whole: np.ndarray, scene: Scene, config: ReferenceConfig) -> np.ndarray:
    """Zero-phase Gaussian, then the rate limiter, then the joint ranges; (T, 2, 22)."""
    velocity, acceleration = _bounds(config, scene.config.embodiment)
    out = np.empty_like(whole)
    limits = _joint_limits(scene)
    for s in range(2):
        values = whole[:, s]
        if config.smoothing_sigma > 0:
            values = gaussian_filter1d(values, config.smoothing_sigma, axis=0, mode="nearest")
            values[0] = whole[0, s]  # the episode's initial pose stays exact
        values = limit_rates(values, velocity, acceleration)
        out[:, s] = np.clip(values, limits[s, :, 0], limits[s, :, 1])
    return out


def palm_errors(solver: _WristSolver, task: Task, track: np.ndarray, f: int, config: ReferenceConfig,
                adjusts: dict[str, GraspAdjust] | None = None) -> dict:
    """Palm errors of the tracked rows against the demonstration's palm targets (frame ⌈k / f⌉ of the segment),
    each moved by its side's grasp adjust (the palm offset is meant)."""
    position, rotation = [], []
    quat = np.zeros(4)
    offsets = {s: (adjusts[s].offset if adjusts else np.eye(4)) for s in leap.SIDES}
    for k in range(len(track)):
        frame = task.reference + math.ceil(k / f)
        for s, side in enumerate(leap.SIDES):
            palm = solver.palm(side, track[k, s])
            target = _pose(task.trajectory[f"{side}_palm_pos"][frame],
                           quat_to_matrix(task.trajectory[f"{side}_palm_quat"][frame])) @ offsets[side]
            position.append(np.linalg.norm(palm[:3, 3] - target[:3, 3]))
            mujoco.mju_mat2Quat(quat, palm[:3, :3].ravel())
            rotation.append(float(quat_distance(quat, matrix_to_quat(target[:3, :3]))))
    position, rotation = np.array(position).reshape(-1, 2), np.array(rotation).reshape(-1, 2)
    missing = ((position > config.palm_position_tolerance) | (rotation > config.palm_rotation_tolerance)).any(axis=1)
    return {"position_median": float(np.median(position)), "position_max": float(position.max()),
            "rotation_median": float(np.median(rotation)), "rotation_max": float(rotation.max()),
            "share_missing": float(missing.mean())}


def _failed(task: Task, embodiment: str, reason: str, palm_error: dict | None = None) -> ReferenceHands:
    empty = np.zeros((0, 2, SIDE_JOINTS))
    return ReferenceHands(task.task_id, embodiment, empty, empty.copy(), {}, False, reason, palm_error or {})


def cache_key(taskset: TaskSet, task: Task, scene: Scene, config: ReferenceConfig) -> str:
    assets = [taskset.assets[m] for m in (task.tool_mesh, task.object_mesh)]
    return digest(VERSION, task.task_id, task.reference, task.end, task.fps,
                  *(task.trajectory[k] for k in sorted(task.trajectory)), asdict(scene.config), asdict(config),
                  *(piece for a in assets for piece in a.convex_pieces), scene.initial_qpos)


def reference_hands(taskset: TaskSet, task: Task, scene: Scene, config: ReferenceConfig | None = None,
                    use_cache: bool = True) -> ReferenceHands:
    """`build_reference`, cached on disk by task content, scene and config."""
    config = config or ReferenceConfig()
    path = cache_dir("reference_hands") / f"{cache_key(taskset, task, scene, config)}.npz"
    if use_cache and path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                return ReferenceHands(task.task_id, meta["embodiment"], data["stage1"], data["track"],
                                      meta["segments"], meta["valid"], meta["reason"], meta["palm_error"],
                                      grasp=meta.get("grasp", {}),
                                      wrist_chart=data["wrist_chart"] if "wrist_chart" in data else identity_charts())
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is rebuilt
    reference = build_reference(scene, task, config)
    meta = {"embodiment": reference.embodiment, "segments": reference.segments, "valid": reference.valid,
            "reason": reference.reason, "palm_error": reference.palm_error, "grasp": reference.grasp}
    if use_cache:
        atomic_savez(path, stage1=reference.stage1, track=reference.track, wrist_chart=reference.wrist_chart,
                     meta=np.array(json.dumps(meta)))
    return reference
