"""`bidexhd render`: a video of a task's replay, retargeted robot hands and demonstration objects."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_TASKSET = "tasks/grab_default.npz"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render", help="render the replay of one task to a video",
        description="Retarget the task's human hands to the robot and render the kinematic replay (robot at the "
                    "retargeted joints, objects at their demonstration poses) from the workspace camera.")
    parser.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (.npz)")
    parser.add_argument("--task", required=True, help="task id as printed by `bidexhd tasks list`")
    parser.add_argument("--out", required=True, help="video file: .mp4 or .gif")
    parser.add_argument("--embodiment", choices=("floating", "arm"), default="floating")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, help="frame rate of the video (default: the demonstration's)")
    parser.add_argument("--frames", default=":", help="frame range START:END (END exclusive), e.g. 0:20")
    parser.add_argument("--stride", type=int, default=1, help="render every k-th frame")
    parser.set_defaults(handler=render_command)


def frame_range(text: str, num_frames: int, stride: int) -> range:
    try:
        start, end = (int(p) if p.strip() else None for p in text.split(":"))
    except ValueError:
        raise ValueError(f"--frames '{text}' is not START:END") from None
    if stride < 1:
        raise ValueError(f"--stride must be ≥ 1, not {stride}")
    frames = range(num_frames)[slice(start, end, stride)]
    if not frames:
        raise ValueError(f"--frames '{text}' selects no frame of the task's {num_frames}")
    return frames


def render_command(args: argparse.Namespace) -> int:
    if Path(args.out).suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"--out {args.out}: unsupported video suffix (use .mp4 or .gif)")
    import numpy as np

    from bidexhd.sim.render import render_frames, write_video
    from bidexhd.sim.retarget import Retargeter, robot_qpos
    from bidexhd.sim.scene import SceneConfig, build_scene
    from bidexhd.tasks.taskset import TaskSet
    from bidexhd.utils.progress import progress

    taskset = TaskSet.load(args.taskset)
    task = taskset.task(args.task)
    frames = frame_range(args.frames, task.num_frames, args.stride)
    scene = build_scene(taskset.assets[task.tool_mesh], taskset.assets[task.object_mesh],
                        SceneConfig(embodiment=args.embodiment))
    result = Retargeter(scene).retarget(task)
    qpos = np.stack([robot_qpos(scene, task, result.joints, f) for f in frames])
    # Chunks: one renderer (≈ 0.4 s to create) per 25 frames, and a progress bar that moves.
    chunks = [qpos[k: k + 25] for k in range(0, len(qpos), 25)]
    images = np.concatenate([render_frames(scene, c, args.width, args.height) for c in progress(chunks, "rendering")])
    fps = args.fps or task.fps / args.stride
    path = write_video(images, args.out, fps=fps)
    print(f"{len(images)} frames of {task.task_id} ({args.embodiment}) written to {path}")
    return 0
