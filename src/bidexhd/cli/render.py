"""`bidexhd render`: a video of a task's replay (retargeted robot hands, demonstration objects), or of a recorded
rollout (`bidexhd rollout`) with its reference trajectory as markers, without simulating again."""

from __future__ import annotations

import argparse
from pathlib import Path

from bidexhd.tasks.taskset import DEFAULT_TASKSET


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render", help="render the replay of one task to a video",
        description="Retarget the task's human hands to the robot and render the kinematic replay (robot at the "
                    "retargeted joints, objects at their demonstration poses) from the workspace camera.")
    parser.add_argument("--taskset", help=f"task-set file (.npz); default: the rollout's, else {DEFAULT_TASKSET}")
    parser.add_argument("--task", help="task id as printed by `bidexhd tasks list` (the replay; not with --rollout)")
    parser.add_argument("--rollout", help="a recording of `bidexhd rollout` (.npz) to render instead of the replay")
    parser.add_argument("--episode", type=int, default=0, help="with --rollout: which recorded episode")
    parser.add_argument("--out", required=True, help="video file: .mp4 or .gif")
    parser.add_argument("--embodiment", choices=("floating", "arm"), default="floating")
    parser.add_argument("--width", type=int, default=640, help="pixels (at least 480 for rollouts people watch)")
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--max-frames", type=int, default=300, help="with --rollout: frames drawn (evenly spaced)")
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
    if args.rollout:
        return render_recording(args)
    if not args.task:
        raise ValueError("--task is required (or --rollout)")
    import numpy as np

    from bidexhd.sim.render import render_frames, write_video
    from bidexhd.sim.retarget import Retargeter, robot_qpos
    from bidexhd.sim.scene import SceneConfig, build_scene
    from bidexhd.tasks.taskset import TaskSet
    from bidexhd.utils.progress import progress

    taskset = TaskSet.load(args.taskset or DEFAULT_TASKSET)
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


def render_recording(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.rollout import Recording
    from bidexhd.report.rollout_video import render_rollout
    from bidexhd.tasks.taskset import TaskSet

    if args.task:
        raise ValueError("--task and --rollout exclude each other: the rollout names its task")
    recording = Recording.load(args.rollout)
    taskset_path = args.taskset or recording.manifest["taskset"]
    video = render_rollout(recording, TaskSet.load(taskset_path), args.out, episode=args.episode, width=args.width,
                           height=args.height, max_frames=args.max_frames, taskset_path=taskset_path)
    print(f"{video.frames} frames of {video.caption} written to {video.path} (poster {video.poster})")
    return 0
