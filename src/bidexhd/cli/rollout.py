"""`bidexhd rollout`: record a policy's episodes on one task (qpos, stages, r1/r2, reward terms) to a .npz file."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "rollout", help="record a checkpoint's or a baseline's episodes on one task",
        description="Run the policy as evaluation does (mean actions, true initial state) on one task and record "
                    "every control step; `bidexhd render --rollout` and `bidexhd view --rollout` replay the file.")
    policy = parser.add_mutually_exclusive_group(required=True)
    policy.add_argument("--checkpoint", help="run directory (its latest checkpoint) or checkpoint file")
    policy.add_argument("--baseline", choices=("hold", "replay"), help="zero delta / zero residual actions")
    parser.add_argument("--taskset", help="task-set file (.npz); default: the checkpoint's (required for baselines)")
    parser.add_argument("--task", required=True, help="task id as printed by `bidexhd tasks list`")
    parser.add_argument("--episodes", type=int, default=1, help="episodes, each from its own reset noise")
    parser.add_argument("--max-steps", type=int, help="stop after this many control steps (default: the time-out)")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="with --baseline: EnvConfig override, dotted for nested fields (e.g. "
                             "reference.grasp_approach=preshape); repeatable. A checkpoint runs in its own "
                             "training config")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="recording file (.npz)")
    parser.set_defaults(handler=rollout_command)


def rollout_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.rollout import record_rollout
    from bidexhd.algorithms.rollout_policy import baseline_policy, checkpoint_policy
    from bidexhd.utils.overrides import parse_overrides

    if args.env and not args.baseline:
        raise ValueError("--env applies to --baseline only: a checkpoint is rolled out in its training env config")
    policy = (baseline_policy(args.baseline, args.seed, parse_overrides(args.env)) if args.baseline
              else checkpoint_policy(args.checkpoint, args.seed))
    taskset = args.taskset or policy.taskset
    if not taskset:
        raise ValueError("--taskset is required with --baseline")
    recording = record_rollout(policy, taskset, args.task, episodes=args.episodes, max_steps=args.max_steps,
                               seed=args.seed)
    path = recording.save(args.out)
    lengths = ", ".join(map(str, recording.arrays["lengths"].tolist()))
    print(f"{recording.episodes} episode(s) of {policy.name} on {args.task} ({lengths} steps) written to {path}")
    return 0
