"""`bidexhd evaluate`: deterministic evaluation of a teacher checkpoint on Train, Test Comb and Test New."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bidexhd.cli.output import print_json, print_table


def register(subparsers: argparse._SubParsersAction) -> None:
    evaluate = subparsers.add_parser(
        "evaluate", help="evaluate a teacher checkpoint per split and per task",
        description="Run a teacher's mean actions on its group's Train, Test Comb and Test New tasks (one env batch "
                    "per split, every env one full episode) and report r1/r2 at eps 0.05, 0.075 and 0.1.")
    evaluate.add_argument("--checkpoint", required=True,
                          help="checkpoint file, or a run directory (its latest checkpoint)")
    evaluate.add_argument("--out", default=None, help="write the result JSON here")
    evaluate.add_argument("--episodes", type=int, default=4, help="episodes per task (envs per task)")
    evaluate.add_argument("--taskset", default=None, help="task-set file (default: the one the teacher trained on)")
    evaluate.add_argument("--nthread", type=int, default=None, help="MuJoCo threads (default: all cores)")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the initial object noise")
    evaluate.add_argument("--json", action="store_true", help="print the result JSON")
    evaluate.set_defaults(handler=evaluate_command)


def evaluate_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.evaluate import evaluate_checkpoint

    result = evaluate_checkpoint(args.checkpoint, taskset=args.taskset, episodes=args.episodes,
                                 nthread=args.nthread, seed=args.seed)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    if args.json:
        print_json(result)
        return 0
    keys = [f"{m}@{eps:g}" for eps in result["thresholds"] for m in ("r1", "r2")]
    rows = []
    for split, entry in result["splits"].items():
        if entry["empty"]:
            rows.append([split, "(no tasks)", *["" for _ in keys]])
            continue
        rows += [[split, task["task_id"], *(task[k] for k in keys)] for task in entry["tasks"]]
        rows.append([split, "mean", *(entry["mean"][k] for k in keys)])
    print(f"{result['algo']} teacher of {tuple(result['group'])}, iteration {result['iteration']}, "
          f"{result['episodes_per_task']} episodes per task")
    print_table(["split", "task", *keys], rows)
    if result["unseen"]:
        print(f"unseen ({' + '.join(result['unseen']['splits'])}) r2@0.1 = {result['unseen']['mean']['r2@0.1']:.3f}")
    if args.out:
        print(f"wrote {args.out}")
    return 0
