"""`bidexhd view`: a task, its demonstration, references and a rollout in the browser (viser)."""

from __future__ import annotations

import argparse
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "view", help="interactive 3D viewer of a task (and a rollout) in the browser",
        description="Serve one scene on a local web server: table, LEAP hands and objects as their MuJoCo meshes, "
                    "the human keypoints and object path, the reference hand trajectory, grasp centres and x̂_0, "
                    "and a rollout with its stage, r1/r2 and reward terms per step. Needs `pip install "
                    "bidexhd[viewer]`.")
    parser.add_argument("--taskset", required=True, help="task-set file (.npz)")
    parser.add_argument("--task", required=True, help="task id as printed by `bidexhd tasks list`")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--rollout", help="a recording of `bidexhd rollout` (.npz) on this task set")
    source.add_argument("--checkpoint", help="record one episode of this checkpoint on the task first")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default: this machine only)")
    parser.add_argument("--port", type=int, default=8080)
    parser.set_defaults(handler=view_command)


def view_command(args: argparse.Namespace) -> int:
    try:
        import viser  # noqa: F401
    except ImportError:
        raise RuntimeError("the viewer needs viser: pip install 'bidexhd[viewer]'") from None
    from bidexhd.algorithms.rollout import Recording, record_rollout
    from bidexhd.algorithms.rollout_policy import checkpoint_policy
    from bidexhd.viewer.app import start_viewer
    from bidexhd.viewer.ports import require_free_port

    require_free_port(args.host, args.port)  # before minutes of recording
    recording = Recording.load(args.rollout) if args.rollout else None
    if args.checkpoint:
        recording = record_rollout(checkpoint_policy(args.checkpoint), args.taskset, args.task)
    viewer = start_viewer(args.taskset, args.task, recording=recording, host=args.host, port=args.port)
    print(f"viewer at {viewer.url} (Ctrl-C stops it)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        viewer.stop()
    return 0
