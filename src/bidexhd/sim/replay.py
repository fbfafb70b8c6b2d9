"""Replay validation (paper §4.2): replay every object–hand trajectory in the simulator and drop invalid tasks.

The replay is kinematic: each frame the objects are put at their demonstration pose and the robots at
their retargeted joints, then MuJoCo's collision detection runs on the scene. Stepping physics instead
would let contacts push the hands out of the objects and hide exactly the penetrations we look for.
A task is invalid when a hand sinks into an object deeper than `penetration_threshold` in more than
`penetration_share` of the frames, when a palm misses its target (position or orientation) in more than
`palm_error_share` of the frames (the IK could not reach it: joint limits, arm workspace), or when a hand
ends up farther than `reach_distance` from its object at the reference frame.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from bidexhd.sim import leap_constants as leap
from bidexhd.sim.retarget import RetargetConfig, RetargetResult, Retargeter, object_geoms, robot_qpos
from bidexhd.sim.scene import Scene, SceneConfig, build_scenes
from bidexhd.tasks.taskset import Task, TaskSet
from bidexhd.utils.progress import progress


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
    reach_distance: float = 0.03
    """m: at the reference frame each hand must be at most this far from the object it handles."""
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    """How the human hands are retargeted before the replay."""


@dataclass
class TaskReport:
    """Outcome of replaying one task; distances in m, angles in rad, over all frames and both sides."""

    task_id: str
    embodiment: str
    valid: bool
    reason: str
    frames: int
    max_penetration: float
    share_penetrating: float
    palm_error_median: float
    palm_error_max: float
    palm_rotation_max: float
    share_missing: float
    tip_error_median: float
    reference_gap: dict[str, float]
    """Per side: distance between the hand's colliders and its object at the reference frame."""
    seconds: float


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


def judge(task: Task, result: RetargetResult, depth: np.ndarray, gaps: dict[str, float],
          config: ReplayConfig) -> list[str]:
    """Human-readable reasons why the task is invalid (empty when it is valid)."""
    reasons, cm = [], 100.0
    for k, side in enumerate(leap.SIDES):
        obj = leap.HANDED_OBJECT[side]
        deep = depth[:, k] > config.penetration_threshold
        if deep.mean() > config.penetration_share:
            reasons.append(f"penetration: {side} hand up to {depth[:, k].max() * cm:.1f} cm inside an object in "
                           f"{deep.mean():.0%} of frames (limit {config.penetration_threshold * cm:.1f} cm in "
                           f"≤ {config.penetration_share:.0%})")
        pos, rot = result.palm_position_error[side], result.palm_rotation_error[side]
        miss = (pos > config.palm_error_threshold) | (rot > config.palm_rotation_threshold)
        if miss.mean() > config.palm_error_share:
            reasons.append(f"reach: {side} palm misses its target in {miss.mean():.0%} of frames (up to "
                           f"{pos.max() * cm:.1f} cm, {np.degrees(rot.max()):.0f}°; limit "
                           f"{config.palm_error_threshold * cm:.1f} cm, "
                           f"{np.degrees(config.palm_rotation_threshold):.0f}° in ≤ {config.palm_error_share:.0%})")
        if gaps[side] > config.reach_distance:
            reasons.append(f"reach: {side} hand {gaps[side] * cm:.1f} cm from the {obj} at the reference frame "
                           f"{task.reference} (limit {config.reach_distance * cm:.1f} cm)")
    return reasons


def validate_task(scene: Scene, task: Task, config: ReplayConfig | None = None,
                  result: RetargetResult | None = None) -> TaskReport:
    """Retarget (unless `result` is given) and replay one task in its scene."""
    config, start = config or ReplayConfig(), time.perf_counter()
    result = result or Retargeter(scene, config.retarget).retarget(task)
    depth = penetrations(scene, task, result.joints)
    gaps = reference_gaps(scene, task, result.joints)
    reasons = judge(task, result, depth, gaps, config)
    sides = leap.SIDES
    pos = np.stack([result.palm_position_error[s] for s in sides], axis=1)
    rot = np.stack([result.palm_rotation_error[s] for s in sides], axis=1)
    miss = (pos > config.palm_error_threshold) | (rot > config.palm_rotation_threshold)
    return TaskReport(
        task_id=task.task_id, embodiment=scene.config.embodiment, valid=not reasons, reason="; ".join(reasons),
        frames=task.num_frames, max_penetration=float(depth.max()),
        share_penetrating=float((depth > config.penetration_threshold).any(axis=1).mean()),
        palm_error_median=float(np.median(pos)), palm_error_max=float(pos.max()), palm_rotation_max=float(rot.max()),
        share_missing=float(miss.any(axis=1).mean()),
        tip_error_median=float(np.median(np.concatenate([result.tip_error[s].ravel() for s in sides]))),
        reference_gap=gaps, seconds=time.perf_counter() - start,
    )


def validate_taskset(taskset: TaskSet, scene_config: SceneConfig | None = None, config: ReplayConfig | None = None,
                     tasks: list[Task] | None = None, show_progress: bool = True) -> list[TaskReport]:
    """Reports for `tasks` (default: every task of the set, valid or not), in order."""
    tasks = taskset.tasks if tasks is None else tasks
    scenes = build_scenes(taskset, scene_config, tasks)
    return [validate_task(scene, task, config)
            for task, scene in progress(list(zip(tasks, scenes, strict=True)), "replaying tasks", show_progress)]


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
             "ref. gap L/R (cm) | reason |", "|---|---|---|---|---|---|---|---|"]
    for r in reports:
        gap = "/".join(f"{r.reference_gap[s] * cm:.1f}" for s in leap.SIDES)
        lines.append(f"| {r.task_id} | {'yes' if r.valid else 'no'} | {r.max_penetration * cm:.1f} | "
                     f"{r.share_penetrating:.0%} | {r.palm_error_median * cm:.1f}/{r.palm_error_max * cm:.1f} | "
                     f"{r.tip_error_median * cm:.1f} | {gap} | {r.reason or '—'} |")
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
    md_path.write_text(f"# Replay validation of {stem} ({embodiments})\n\n{passed} of {len(reports)} tasks valid.\n\n"
                       + report_table(reports))
    return [json_path, md_path]
