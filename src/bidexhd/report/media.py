"""Rollout GIFs of a teacher checkpoint: its mean actions on a few tasks, one env per task, rendered small.

One env batch runs every chosen task until each has finished its first episode (at most `max_steps`
control steps); the frames of an env stop at the step its episode ends (the env resets right after).
Frames are subsampled to at most `max_frames` and drawn at `width`×`height` with the software renderer, so
a few tasks take seconds on a CPU.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.algorithms.teacher_pool import TeacherPool, TeacherRun
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import SPLITS, Task, TaskSet


@dataclass(frozen=True)
class Rollout:
    task_id: str
    split: str
    path: Path
    """The GIF."""
    steps: int
    metrics: dict[str, float]
    """The rendered episode's r1/r2 ({} when it had not finished within max_steps)."""


def pick_tasks(taskset: TaskSet, group: tuple[str, str, str], count: int) -> list[Task]:
    """Up to `count` tasks of the group: the first of each split, then more Train tasks."""
    by_split = {split: taskset.select(group, split) for split in SPLITS}
    chosen = [tasks[0] for tasks in by_split.values() if tasks]
    chosen += [t for t in by_split["train"][1:] if t not in chosen]
    return chosen[:count]


def teacher_rollouts(checkpoint: str | Path, out_dir: str | Path, *, count: int = 3, taskset: str | Path | None = None,
                     max_steps: int = 150, max_frames: int = 24, width: int = 192, height: int = 144,
                     fps: float = 10.0, seed: int = 0) -> list[Rollout]:
    from bidexhd.sim.render import render_frames, write_video
    from bidexhd.sim.scene import build_scenes

    path = resolve_checkpoint(checkpoint)
    payload = load_checkpoint(path)
    if payload.get("policy", "teacher") != "teacher":
        raise ValueError(f"{path}: field 'policy' is '{payload['policy']}'; rollouts are rendered for teachers")
    config = TeacherConfig.from_dict(payload["config"])
    loaded = TaskSet.load(taskset or config.taskset)
    tasks = pick_tasks(loaded, config.group, count)
    if not tasks:
        raise ValueError(f"{checkpoint}: group {config.group} has no valid task in {taskset or config.taskset}")
    env_config = config.env_config()
    env_config.seed = seed
    env = BimanualEnv(loaded, len(tasks), nthread=1, config=env_config, tasks=tasks, device=config.device)
    try:
        qpos, finished, metrics = _run(env, TeacherRun(str(path), path, config, payload["modules"]), max_steps, seed)
    finally:
        env.close()
    scenes = build_scenes(loaded, env_config.scene, tasks)
    for scene in scenes:
        scene.model.vis.quality.offsamples = 0  # no multisampling: half the software-rendering time
    rollouts = []
    for i, task in enumerate(tasks):
        frames = qpos[: finished[i], i]
        frames = frames[np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int)]
        path = Path(out_dir) / f"rollout_{i}_{task.split}.gif"
        write_video(render_frames(scenes[i], frames, width, height), path, fps=fps)
        rollouts.append(Rollout(task.task_id, task.split, path, int(finished[i]), metrics[i]))
    return rollouts


def _run(env: BimanualEnv, run: TeacherRun, max_steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """(qpos (T, N, nq) before each env's episode ended, steps each env ran, each env's episode metrics)."""
    policy = TeacherPool([run], env).label  # the teacher's clipped mean actions, as evaluation runs them
    finished = np.full(env.num_envs, max_steps)
    metrics: list[dict[str, float]] = [{} for _ in range(env.num_envs)]
    obs, _ = env.reset(seed=seed)
    frames = [env.physics.qpos.copy()]
    for step in range(1, max_steps):
        with torch.no_grad():
            obs, _, _, _, info = env.step(policy(obs))
        frames.append(env.physics.qpos.copy())
        episode = info.get("episode")
        # one env per task, so an episode's task index is its env's index
        for row, env_id in enumerate(episode["task_index"].tolist() if episode else []):
            if finished[env_id] == max_steps:
                finished[env_id] = step  # this step's frame is already the reset state
                metrics[env_id] = {k: float(v[row]) for k, v in episode.items() if "@" in k}
        if (finished < max_steps).all():
            break
    return np.stack(frames), finished, metrics
