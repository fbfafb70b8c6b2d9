"""Rollout videos of a checkpoint (teacher, student or BC) for the report: one recorded episode per chosen task.

Each task is recorded with `algorithms/rollout.py` (the policy's mean actions, as evaluation runs it, at most
`max_steps` control steps) and rendered with `report/rollout_video.py`: the code path of `bidexhd rollout` and
`bidexhd render --rollout`, so the report shows exactly what those commands give.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from bidexhd.tasks.taskset import SPLITS, Task, TaskSet


@dataclass(frozen=True)
class RenderOptions:
    width: int = 480
    """Video width (px); the fingers need 480 or more."""
    height: int = 360
    """Video height (px)."""
    max_frames: int = 120
    """Frames drawn per episode (evenly spaced; the video still plays in real time)."""
    max_steps: int | None = None
    """Control steps recorded per episode (None: until the episode ends)."""


@dataclass(frozen=True)
class Rollout:
    task_id: str
    split: str
    video: Path
    """The MP4 (or a GIF when no H.264 encoder was found)."""
    poster: Path
    """A PNG still, shown before the video plays and where video is not supported."""
    caption: str
    """Task, split, policy and the episode's r1/r2."""


def pick_tasks(taskset: TaskSet, groups: list[tuple[str, str, str]], count: int) -> list[Task]:
    """Up to `count` tasks of the groups: the first of each split, then more Train tasks."""
    by_split = {split: [t for g in groups for t in taskset.select(g, split)] for split in SPLITS}
    chosen = [tasks[0] for tasks in by_split.values() if tasks]
    chosen += [t for t in by_split["train"][1:] if t not in chosen]
    return chosen[:count]


def checkpoint_rollouts(checkpoint: str | Path, groups: list[tuple[str, str, str]], out_dir: str | Path, *,
                        count: int = 3, taskset: str | Path | None = None, options: RenderOptions | None = None,
                        seed: int = 0, prefix: str = "rollout") -> list[Rollout]:
    from bidexhd.algorithms.rollout import record_rollout
    from bidexhd.algorithms.rollout_policy import checkpoint_policy
    from bidexhd.report.rollout_video import render_rollout

    options = options or RenderOptions()
    policy = checkpoint_policy(checkpoint, seed)
    taskset_path = taskset or policy.taskset
    loaded = TaskSet.load(taskset_path)
    tasks = pick_tasks(loaded, groups, count)
    if not tasks:
        raise ValueError(f"{checkpoint}: groups {groups} have no valid task in {taskset_path}")
    rollouts = []
    for i, task in enumerate(tasks):
        recording = record_rollout(policy, taskset_path, task.task_id, max_steps=options.max_steps, seed=seed)
        video = render_rollout(recording, loaded, Path(out_dir) / f"{prefix}_{i}_{task.split}.mp4",
                               width=options.width, height=options.height, max_frames=options.max_frames,
                               taskset_path=taskset_path)
        rollouts.append(Rollout(task.task_id, task.split, video.path, video.poster, video.caption))
    return rollouts
