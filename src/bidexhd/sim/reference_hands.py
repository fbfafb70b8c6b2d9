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
4. **track**: the retargeted joints of the tracked segment, at the tracking clock (f control steps per demo frame:
   the env passes its own, `EnvConfig.tracking_frequency`; without one, the data's own rate; linearly
   interpolated), fingers still squeezed.

With `grasp_approach="preshape"` steps 1–2 instead end the approach at a pre-grasp (the grasp at frame g backed off
from the object, fingers opened), move straight onto the grasp and close every finger at once; `clear_table` first
turns the placed grasp about the object's centre until the hand clears the table (sim/table_clearance.py).

Stage 1 plays 1–3, stage 2 plays 4 from the stage switch. Everything is at the control rate and smoothed: a
zero-phase Gaussian, then a limiter that bounds each joint's change per control step and the change of that
change (no frame-to-frame jumps; the floating wrist's Euler branch switches become bounded turns). A task whose
reference cannot be built (retargeting failure, NaN, palms missing their targets in the tracked segment) is
flagged with the reason and carries empty arrays, never NaN or a partial reference. Results are cached on disk by
task content, scene and config, like the convex pieces.

Settings: `reference_config.py`; palm poses and the wrist solver: `reference_poses.py`; where the hands grasp
(pre-shape, table clearance): `grasp_placement.py`; smoothing: `reference_smoothing.py`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.grasp_placement import FLEXION, pregrasp, preshaped, table_cleared, towards_objects
from bidexhd.sim.grasp_search import EpisodePaths, GraspAdjust, search_grasps
from bidexhd.sim.reference_config import ReferenceConfig
from bidexhd.sim.reference_poses import WristSolver, min_jerk, object_pose, pose, pose_path, start_pose
from bidexhd.sim.reference_smoothing import resample, smooth
from bidexhd.sim.retarget import Retargeter
from bidexhd.sim.scene import Scene
from bidexhd.sim.servo_lead import commanded, servo_lags
from bidexhd.sim.stages import tracking_frequency
from bidexhd.sim.wrist_chart import choose_chart, identity_charts
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.cache import atomic_savez, cache_dir, digest
from bidexhd.utils.rotations import matrix_to_quat, quat_distance, quat_to_matrix

VERSION = 5  # 5: the squeeze ramps once to grip_squeeze (before: its steps summed, ~4.5 × grip_squeeze in stage 1)
SIDE_JOINTS = leap.SIDE_DOF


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


def carry_object_path(scene: Scene, task: Task, side: str, config: ReferenceConfig, rows: int) -> np.ndarray:
    """(rows, 3): where one side's object is meant to be at each stage-1 row: its start pose until the carry, then
    the carry's path to x̂_0, which ends on the last row (the carry closes every side's stage 1)."""
    start = start_pose(scene, side)
    carried = pose_path(start, object_pose(task, side, task.reference), config.carry_speed,
                         config.carry_turn_speed, scene.config.control_dt)
    return np.stack([start[:3, 3]] * max(0, rows - len(carried)) + [c[:3, 3] for c in carried])[-rows:]


def side_reference(scene: Scene, task: Task, side: str, joints: np.ndarray, solver: WristSolver, f: int,
                    squeeze: np.ndarray, config: ReferenceConfig,
                    adjust: GraspAdjust) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """One side's (stage-1 rows, (approach end, grasp end), tracked rows), unsmoothed; see the module doc.
    `adjust` moves the palm rigidly in its own frame from the grasp on and closes the flexion joints further."""
    dt, g = scene.config.control_dt, task.reference
    start = start_pose(scene, side)
    squeeze = squeeze + adjust.closure * (squeeze > 0)
    # the human's palm relative to the object, frames 0..g, placed on the object's simulated start pose
    relative = [np.linalg.inv(object_pose(task, side, k)) @ solver.retargeted_palm(side, joints[k]) @ adjust.offset
                for k in range(g + 1)]
    placed = [start @ r for r in relative]
    initial = scene.initial_qpos[scene.sides[side].qpos_adr].copy()
    rows = [initial]

    def add_poses(poses, fingers):
        wrists = solver.solve_path(side, poses, rows[-1][: leap.WRIST_DOF])
        rows.extend(np.concatenate([wrist, hand]) for wrist, hand in zip(wrists, fingers, strict=True))

    preshape = config.grasp_approach == "preshape"
    if preshape:
        open_hand = preshaped(scene, side, joints[g, leap.WRIST_DOF:], config)
        first, first_hand = pregrasp(task, side, start, placed[g], config.preshape_standoff), open_hand
    else:
        first, first_hand = placed[0], joints[0, leap.WRIST_DOF:]
    above = first.copy()
    above[2, 3] += config.approach_clearance
    path = pose_path(solver.palm(side, initial), above, config.approach_speed, config.approach_turn_speed, dt)
    add_poses(path, [initial[leap.WRIST_DOF:]] * len(path))
    descent = pose_path(above, first, config.approach_speed, config.approach_turn_speed, dt,
                         min_steps=round(config.descend_seconds / dt))
    blend = min_jerk(len(descent))[:, None]
    add_poses(descent, (1 - blend) * initial[leap.WRIST_DOF:] + blend * first_hand)
    approach_end = len(rows)
    if preshape:
        insert = pose_path(first, placed[g], config.approach_speed, config.approach_turn_speed, dt,
                            min_steps=round(config.insert_seconds / dt))
        add_poses(insert, [open_hand] * len(insert))
        close = min_jerk(max(1, round(config.close_seconds / dt)))[:, None]
        add_poses([placed[g]] * len(close), (1 - close) * open_hand + close * joints[g, leap.WRIST_DOF:])
    else:
        grasp_frames = resample(np.stack(placed), f)
        poses = [pose(p[:3, 3], Rotation.from_matrix(p[:3, :3]).as_matrix()) for p in grasp_frames]  # orthonormal
        add_poses(poses, resample(joints[: g + 1, leap.WRIST_DOF:], f))
    closed = rows[-1]
    rows.extend(closed + r * squeeze for r in min_jerk(config.grip_steps)[:, None])
    grasp_end = len(rows)
    carried = pose_path(start, object_pose(task, side, g), config.carry_speed, config.carry_turn_speed, dt)
    add_poses([c @ relative[-1] for c in carried], [rows[-1][leap.WRIST_DOF:]] * len(carried))
    tracked = joints[g: task.end + 1].copy()
    palms = [solver.retargeted_palm(side, row) @ adjust.offset for row in tracked]
    tracked[:, : leap.WRIST_DOF] = solver.solve_path(side, palms, rows[-1][: leap.WRIST_DOF])  # the carry's branch
    tracked[:, leap.WRIST_DOF:] += squeeze[leap.WRIST_DOF:]
    return np.stack(rows), (approach_end, grasp_end), resample(tracked, f)


def reference_frequency(scene: Scene, task: Task, f: int | None = None) -> int:
    """Control steps per demonstration step of the tracked rows: `f` if given (the env passes its own clock,
    `EnvConfig.tracking_frequency`), else the data's own rate. The env's clock and its reference must agree."""
    return f or tracking_frequency(1.0 / scene.config.control_dt, task.fps)


def build_reference(scene: Scene, task: Task, config: ReferenceConfig | None = None,
                    f: int | None = None) -> ReferenceHands:
    """The reference of one task in `scene` (uncached; see `reference_hands`), its tracked segment at `f` control
    steps per demonstration step (`reference_frequency`)."""
    config = config or ReferenceConfig()
    embodiment = scene.config.embodiment
    try:
        retargeter = Retargeter(scene, config.retarget)
        joints = retargeter.retarget(task).joints
    except Exception as error:  # the QP solver or mink can fail on degenerate targets
        return _failed(task, embodiment, f"retargeting failed: {error}")
    if not all(np.isfinite(joints[s]).all() for s in leap.SIDES):
        return _failed(task, embodiment, "retargeting gave NaN or inf joints")
    f = reference_frequency(scene, task, f)
    solver = wrist_solver(scene, task, joints, retargeter, f, config)
    scene = solver.scene  # the grasp search replays on the charted physics
    human = {s: GraspAdjust() for s in leap.SIDES}
    start, table = table_cleared(scene, task, joints, solver, config) if config.clear_table else (human, {})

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

        towards = towards_objects(task, joints, solver) if config.grasp_search.reach > 0 else None
        searched, summary = search_grasps(scene, commands, episode_paths(scene, task, config, f), config.grasp_search,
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
                 config: ReferenceConfig) -> WristSolver:
    """The wrist solver of a task's reference: on its episode's charts (floating wrist, `wrist_chart`), else on
    the world-aligned hinge axes."""
    solver = WristSolver(scene, retargeter)
    if scene.config.embodiment != "floating" or not config.wrist_chart:
        return solver
    human = {s: GraspAdjust() for s in leap.SIDES}
    return WristSolver(scene, retargeter, _episode_charts(scene, task, joints, solver, f, config, human))


def _episode_charts(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: WristSolver, f: int,
                    config: ReferenceConfig, human: dict[str, GraspAdjust]) -> np.ndarray:
    """(2, 3, 3): each side's chart, from the hinge rotations of the human grasp's reference on the world-aligned
    chart (a searched grasp turns the palm by a few tenths of a radian, within the chart's margin)."""
    squeeze = np.zeros(SIDE_JOINTS)
    charts = []
    for side in leap.SIDES:
        stage1, _, track = side_reference(scene, task, side, joints[side], solver, f, squeeze, config, human[side])
        charts.append(choose_chart(solver.hinge_rotations(side, np.concatenate([stage1, track])),
                                   config.chart_keep_margin))
    return np.stack(charts)


def _rows(reference: ReferenceHands) -> tuple[np.ndarray, np.ndarray]:
    return reference.stage1, reference.track


def episode_paths(scene: Scene, task: Task, config: ReferenceConfig, f: int | None = None) -> EpisodePaths:
    """Where the episode wants each side's object: the carry path, then the tracked demonstration at `f`."""
    keys = [leap.HANDED_OBJECT[s] for s in leap.SIDES]

    def carry(rows: int) -> np.ndarray:
        return np.stack([carry_object_path(scene, task, s, config, rows) for s in leap.SIDES], axis=1)

    return EpisodePaths(carry, np.stack([task.tracked(f"{k}_pos") for k in keys], axis=1),
                        np.stack([task.trajectory[f"{k}_pos"][task.reference] for k in keys]),
                        reference_frequency(scene, task, f))


def _assemble(scene: Scene, task: Task, joints: dict[str, np.ndarray], solver: WristSolver, f: int,
              config: ReferenceConfig, adjusts: dict[str, GraspAdjust]) -> ReferenceHands:
    """Both sides' smoothed reference from the retargeted joints, each side's grasp adjusted."""
    squeeze = np.zeros(SIDE_JOINTS)
    squeeze[FLEXION] = config.grip_squeeze
    stage1, track, segments = {}, {}, {}
    for side in leap.SIDES:
        stage1[side], segments[side], track[side] = side_reference(scene, task, side, joints[side], solver, f,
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
    whole = smooth(whole, scene, config)
    return ReferenceHands(task.task_id, scene.config.embodiment, whole[:length1], whole[length1:],
                          {"approach": [0, approach_end], "grasp": [approach_end, grasp_end],
                           "carry": [grasp_end, length1]}, True, wrist_chart=solver.charts.copy())


def palm_errors(solver: WristSolver, task: Task, track: np.ndarray, f: int, config: ReferenceConfig,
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
            target = pose(task.trajectory[f"{side}_palm_pos"][frame],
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


def cache_key(taskset: TaskSet, task: Task, scene: Scene, config: ReferenceConfig, f: int | None = None) -> str:
    assets = [taskset.assets[m] for m in (task.tool_mesh, task.object_mesh)]
    # a reference at the data's own rate keeps the key it had before f was an argument
    slower = [f] if reference_frequency(scene, task, f) != reference_frequency(scene, task) else []
    return digest(VERSION, task.task_id, task.reference, task.end, task.fps,
                  *(task.trajectory[k] for k in sorted(task.trajectory)), asdict(scene.config),
                  {**asdict(config), "grasp_search": config.grasp_search.keyed()},
                  *(piece for a in assets for piece in a.convex_pieces), scene.initial_qpos, *slower)


def reference_hands(taskset: TaskSet, task: Task, scene: Scene, config: ReferenceConfig | None = None,
                    use_cache: bool = True, f: int | None = None) -> ReferenceHands:
    """`build_reference`, cached on disk by task content, scene, config and f."""
    config = config or ReferenceConfig()
    path = cache_dir("reference_hands") / f"{cache_key(taskset, task, scene, config, f)}.npz"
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
    reference = build_reference(scene, task, config, f)
    meta = {"embodiment": reference.embodiment, "segments": reference.segments, "valid": reference.valid,
            "reason": reference.reason, "palm_error": reference.palm_error, "grasp": reference.grasp}
    if use_cache:
        atomic_savez(path, stage1=reference.stage1, track=reference.track, wrist_chart=reference.wrist_chart,
                     meta=np.array(json.dumps(meta)))
    return reference
