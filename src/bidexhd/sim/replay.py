"""Replay validation (paper §4.2): replay every object–hand trajectory in the simulator and drop invalid tasks.

The replay is kinematic: each frame the objects are put at their demonstration pose and the robots at
their retargeted joints, then MuJoCo's collision detection runs on the scene. Stepping physics instead
would let contacts push the hands out of the objects and hide exactly the penetrations we look for.
A task is invalid when a hand sinks into an object deeper than `penetration_threshold` in more than
`penetration_share` of the judged frames, when a palm misses its target (position or orientation) in more
than `palm_error_share` of them (the IK could not reach it: joint limits, arm workspace), or when at the
reference frame a hand is more than `reach_distance` farther from its object than the human hand was.
Judged frames: the tracked segment by default, since the policy learns its own approach (stage 1).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.retarget import RetargetConfig, Retargeter, RetargetResult, object_geoms, robot_qpos
from bidexhd.sim.scene import Scene, SceneConfig, build_scene
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.progress import progress
from bidexhd.utils.rotations import rotate


@dataclass(kw_only=True)
class ReplayConfig:
    penetration_threshold: float = 0.015
    """m: a frame penetrates when some hand or arm geom is this deep inside an object."""
    penetration_share: float = 0.05
    """Largest share of frames that may penetrate."""
    palm_error_threshold: float = 0.03
    """m: a frame misses when a palm is this far from its target."""
    palm_rotation_threshold: float = 0.5
    """rad: a frame also misses when a palm is turned this far from its target."""
    palm_error_share: float = 0.05
    """Largest share of frames that may miss."""
    segment: Literal["tracked", "all"] = "tracked"
    """Frames the thresholds apply to: "tracked" (reference..end, what stage 2 tracks; the approach before
    it is the policy's own) or "all"."""
    reach_distance: float = 0.03
    """m: at the reference frame a hand may be at most this much farther from its object than the human
    hand was (the human is 4-14 cm away in some tasks whose reference precedes a grasp)."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """How the human hands are retargeted before the replay."""
    stage1_distance: float = 0.1
    """m: a task whose two objects both start within this distance of their reference positions gets a note
    (not invalid): at ε_succ = this value (the paper's 0.1) its stage 1 is met by holding still."""


@dataclass
class TaskReport:
    """Outcome of replaying one task; distances in m, angles in rad, over both sides."""

    task_id: str
    embodiment: str
    valid: bool
    reason: str
    notes: str
    """Findings that do not invalidate the task (e.g. a hand that grasps after the reference frame)."""
    frames: int
    """Frames judged (the segment of `ReplayConfig.segment`); every statistic below is over them."""
    max_penetration: float
    share_penetrating: float
    """Share of frames where either hand is deeper than `penetration_threshold` in an object."""
    palm_error_median: float
    palm_error_max: float
    palm_rotation_max: float
    share_missing: float
    """Share of frames where either palm misses its target (position or orientation threshold)."""
    tip_error_median: float
    """Robot tip sites to the human fingertips."""
    reference_gap: dict[str, float]
    """Per side: distance between the hand's colliders and its object at the reference frame (< 0: inside)."""
    human_reference_gap: dict[str, float]
    """Per side: the demonstration's fingertips and palm to its object at the reference frame."""
    seconds: float
    start_reference_distance: dict[str, float] = field(default_factory=dict)
    """Per side: the object's initial position in the scene to its reference position x̂_0."""


def geom_owner(scene: Scene) -> np.ndarray:
    """Per geom: 0 left robot, 1 right robot, 2 an object, -1 anything else (table, floor, visual meshes)."""
    model = scene.model
    owner = np.full(model.ngeom, -1)
    for k, side in enumerate(leap.SIDES):
        prefix = leap.PREFIX[side]
        owner[[g for g in range(model.ngeom) if model.geom_contype[g]
               and model.body(model.geom_bodyid[g]).name.startswith(prefix)]] = k
    owner[object_geoms(model, scene)] = 2
    return owner


def penetrations(scene: Scene, task: Task, joints: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 2) deepest robot–object penetration per frame and side (0 when none), either object."""
    model, data = scene.model, mujoco.MjData(scene.model)
    owner = geom_owner(scene)
    depth = np.zeros((task.num_frames, len(leap.SIDES)))
    for f in range(task.num_frames):
        data.qpos[:] = robot_qpos(scene, task, joints, f)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        n = data.ncon
        if n == 0:
            continue
        pair = owner[data.contact.geom[:n]]
        dist = data.contact.dist[:n]
        for k in range(len(leap.SIDES)):
            hit = ((pair[:, 0] == k) & (pair[:, 1] == 2)) | ((pair[:, 1] == k) & (pair[:, 0] == 2))
            if hit.any():
                depth[f, k] = max(0.0, -float(dist[hit].min()))
    return depth


def reference_gaps(scene: Scene, task: Task, joints: dict[str, np.ndarray], limit: float = 0.2) -> dict[str, float]:
    """Per side, the smallest distance between the side's hand colliders and its own object (capped at
    `limit`) at the reference frame."""
    model, data = scene.model, mujoco.MjData(scene.model)
    data.qpos[:] = robot_qpos(scene, task, joints, task.reference)
    mujoco.mj_kinematics(model, data)
    owner, fromto = geom_owner(scene), np.zeros(6)
    gaps = {}
    for k, (side, index) in enumerate(scene.sides.items()):
        hand = np.flatnonzero(owner == k)
        pieces = [g for g in np.flatnonzero(owner == 2) if model.geom_bodyid[g] == index.object_body_id]
        best = limit
        for piece in pieces:
            # Bounding spheres first: mj_geomDistance on every pair would cost ~70 × 40 GJK calls.
            near = hand[np.linalg.norm(data.geom_xpos[hand] - data.geom_xpos[piece], axis=1)
                        < model.geom_rbound[hand] + model.geom_rbound[piece] + best]
            for g in near:
                best = min(best, mujoco.mj_geomDistance(model, data, int(g), int(piece), best, fromto))
        gaps[side] = float(best)
    return gaps


def human_gaps(task: Task, taskset_assets: dict, frame: int) -> dict[str, float]:
    """Per side, the demonstration's own hand–object distance at `frame`: fingertips and palm target to the
    object's surface samples."""
    gaps = {}
    for side in leap.SIDES:
        key = leap.HANDED_OBJECT[side]
        asset = taskset_assets[task.tool_mesh if key == "tool" else task.object_mesh]
        tr = task.trajectory
        points = rotate(tr[f"{key}_quat"][frame], asset.surface_points) + tr[f"{key}_pos"][frame]
        hand = np.vstack([tr[f"{side}_fingertips"][frame], tr[f"{side}_palm_pos"][frame]])
        gaps[side] = float(np.linalg.norm(points[None] - hand[:, None], axis=-1).min())
    return gaps


def start_reference_distances(scene: Scene, task: Task) -> dict[str, float]:
    """Per side: how far (m) the side's object starts in the scene from its reference position."""
    distances = {}
    for side in leap.SIDES:
        adr = getattr(scene, side).object_qpos_adr
        reference = task.trajectory[f"{leap.HANDED_OBJECT[side]}_pos"][task.reference]
        distances[side] = float(np.linalg.norm(scene.initial_qpos[adr : adr + 3] - reference))
    return distances


def judge(task: Task, result: RetargetResult, depth: np.ndarray, gaps: dict[str, float],
          human: dict[str, float], config: ReplayConfig,
          start: dict[str, float] | None = None) -> tuple[list[str], list[str]]:
    """(reasons the task is invalid, notes that do not invalidate it), human-readable; `start`: the
    start-to-reference distances per side."""
    reasons, notes, cm = [], [], 100.0
    if start and all(start[side] <= config.stage1_distance for side in leap.SIDES):
        notes.append(f"stage 1 needs no manipulation at ε_succ {config.stage1_distance * cm:.0f} cm: the objects "
                     f"start {start['left'] * cm:.1f} / {start['right'] * cm:.1f} cm (left / right) from their "
                     "reference positions")
    frames = segment_frames(task, config)
    for k, side in enumerate(leap.SIDES):
        obj, d = leap.HANDED_OBJECT[side], depth[frames, k]
        deep = d > config.penetration_threshold
        if deep.mean() > config.penetration_share:
            reasons.append(f"penetration: {side} hand up to {d.max() * cm:.1f} cm inside an object in "
                           f"{deep.mean():.0%} of {config.segment} frames "
                           f"(limit {config.penetration_threshold * cm:.1f} cm in ≤ {config.penetration_share:.0%})")
        pos, rot = result.palm_position_error[side][frames], result.palm_rotation_error[side][frames]
        miss = (pos > config.palm_error_threshold) | (rot > config.palm_rotation_threshold)
        if miss.mean() > config.palm_error_share:
            reasons.append(f"reach: {side} palm misses its target in {miss.mean():.0%} of {config.segment} frames "
                           f"(up to {pos.max() * cm:.1f} cm, {np.degrees(rot.max()):.0f}°, limit "
                           f"{config.palm_error_threshold * cm:.1f} cm, "
                           f"{np.degrees(config.palm_rotation_threshold):.0f}° in ≤ {config.palm_error_share:.0%})")
        if gaps[side] > human[side] + config.reach_distance:
            reasons.append(f"reach: {side} hand {gaps[side] * cm:.1f} cm from the {obj} at the reference frame "
                           f"{task.reference}, the human hand {human[side] * cm:.1f} cm (limit "
                           f"+{config.reach_distance * cm:.1f} cm)")
        if human[side] > config.reach_distance:
            notes.append(f"the human {side} hand is {human[side] * cm:.1f} cm from the {obj} at the reference frame "
                         f"{task.reference}: the reference frame precedes that grasp")
    return reasons, notes


def segment_frames(task: Task, config: ReplayConfig) -> slice:
    if config.segment not in ("tracked", "all"):
        raise ValueError(f"ReplayConfig.segment must be 'tracked' or 'all', not {config.segment!r}")
    return slice(task.reference, task.end + 1) if config.segment == "tracked" else slice(None)


def validate_task(scene: Scene, task: Task, assets: dict, config: ReplayConfig | None = None,
                  result: RetargetResult | None = None) -> TaskReport:
    """Retarget (unless `result` is given) and replay one task in its scene; `assets` is `TaskSet.assets`."""
    config, start = config or ReplayConfig(), time.perf_counter()
    result = result or Retargeter(scene, config.retarget).retarget(task)
    depth = penetrations(scene, task, result.joints)
    gaps, human = reference_gaps(scene, task, result.joints), human_gaps(task, assets, task.reference)
    start_distance = start_reference_distances(scene, task)
    reasons, notes = judge(task, result, depth, gaps, human, config, start_distance)
    frames, sides = segment_frames(task, config), leap.SIDES
    pos = np.stack([result.palm_position_error[s][frames] for s in sides], axis=1)
    rot = np.stack([result.palm_rotation_error[s][frames] for s in sides], axis=1)
    miss = (pos > config.palm_error_threshold) | (rot > config.palm_rotation_threshold)
    return TaskReport(
        task_id=task.task_id, embodiment=scene.config.embodiment, valid=not reasons, reason="; ".join(reasons),
        notes="; ".join(notes), frames=int(depth[frames].shape[0]), max_penetration=float(depth[frames].max()),
        share_penetrating=float((depth[frames] > config.penetration_threshold).any(axis=1).mean()),
        palm_error_median=float(np.median(pos)), palm_error_max=float(pos.max()), palm_rotation_max=float(rot.max()),
        share_missing=float(miss.any(axis=1).mean()),
        tip_error_median=float(np.median(np.concatenate([result.tip_error[s][frames].ravel() for s in sides]))),
        reference_gap=gaps, human_reference_gap=human, seconds=time.perf_counter() - start,
        start_reference_distance=start_distance,
    )


def validate_taskset(taskset: TaskSet, scene_config: SceneConfig | None = None, config: ReplayConfig | None = None,
                     tasks: list[Task] | None = None, show_progress: bool = True) -> list[TaskReport]:
    """Reports for `tasks` (default: every task of the set, valid or not), in order."""
    tasks = taskset.tasks if tasks is None else tasks
    reports, scene = [], None
    # One scene at a time: a compiled scene is ~100 MB, `build_scenes` would hold one per mesh pair.
    for task in progress(tasks, "replaying tasks", show_progress):
        if scene is None or (scene.tool_mesh, scene.object_mesh) != (task.tool_mesh, task.object_mesh):
            scene = build_scene(taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh], scene_config)
        reports.append(validate_task(scene, task, taskset.assets, config))
    return reports


def mark_tasks(taskset: TaskSet, reports: list[TaskReport]) -> None:
    """Set `valid` and `invalid_reason` of the reported tasks (a later validation overrides an earlier one)."""
    for report in reports:
        task = taskset.task(report.task_id)
        task.valid = report.valid
        task.invalid_reason = "" if report.valid else f"replay ({report.embodiment}): {report.reason}"


def report_table(reports: list[TaskReport]) -> str:
    """Markdown table of the reports, one row per task."""
    cm = 100.0
    lines = ["| task | valid | max pen. (cm) | pen. frames | palm err. med/max (cm) | tip err. med (cm) | "
             "ref. gap L/R (cm) | start→ref. L/R (cm) | reason |", "|---|---|---|---|---|---|---|---|---|"]
    for r in reports:
        gap = "/".join(f"{r.reference_gap[s] * cm:.1f}" for s in leap.SIDES)
        start = "/".join(f"{r.start_reference_distance[s] * cm:.1f}" for s in leap.SIDES) or "—"
        lines.append(f"| {r.task_id} | {'yes' if r.valid else 'no'} | {r.max_penetration * cm:.1f} | "
                     f"{r.share_penetrating:.0%} | {r.palm_error_median * cm:.1f}/{r.palm_error_max * cm:.1f} | "
                     f"{r.tip_error_median * cm:.1f} | {gap} | {start} | {r.reason or '—'} |")
    return "\n".join(lines) + "\n"


def write_reports(reports: list[TaskReport], directory: str | Path, stem: str, config: ReplayConfig) -> list[Path]:
    """`<stem>.validation.json` (config + reports) and `<stem>.validation.md` in `directory`."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    passed = sum(r.valid for r in reports)
    payload = {"config": asdict(config), "tasks": len(reports), "valid": passed,
               "reports": [asdict(r) for r in reports]}
    json_path, md_path = directory / f"{stem}.validation.json", directory / f"{stem}.validation.md"
    json_path.write_text(json.dumps(payload, indent=2) + "\n")
    embodiments = ", ".join(sorted({r.embodiment for r in reports}))
    trivial = sum("stage 1 needs no manipulation" in r.notes for r in reports)
    md_path.write_text(f"# Replay validation of {stem} ({embodiments})\n\n{passed} of {len(reports)} tasks valid; "
                       f"in {trivial} both objects start within {config.stage1_distance * 100:.0f} cm of their "
                       "reference positions (stage 1 met by holding still; see notes in the JSON).\n\n"
                       + report_table(reports))
    return [json_path, md_path]
