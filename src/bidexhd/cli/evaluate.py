"""`bidexhd evaluate`: deterministic evaluation of a teacher, student or BC checkpoint, or of a baseline policy
(`--baseline hold|replay`, see algorithms/evaluate_baseline.py), on Train, Test Comb and Test New."""

from __future__ import annotations

import argparse
import dataclasses
from contextlib import nullcontext
from pathlib import Path

from bidexhd.algorithms.evaluation_config import EvaluationConfig
from bidexhd.cli.config_flags import add_config_flags, config_from_args
from bidexhd.cli.output import parse_group, print_json, print_table


def register(subparsers: argparse._SubParsersAction) -> None:
    evaluate = subparsers.add_parser(
        "evaluate", help="evaluate a teacher, student or BC checkpoint, or a baseline, per split and per task",
        description="Run a policy's mean actions on its Train, Test Comb and Test New tasks (a teacher: its group's; "
                    "a student or BC policy: its category's groups; one env batch per split, every env one full "
                    "episode) and report r1/r2 at eps 0.05, 0.075 and 0.1. --baseline instead runs a policy that "
                    "learns nothing on --taskset's tasks (--group's, or every group's): hold (zero delta actions, "
                    "the hands hold still) or replay (zero residual actions, the hands replay the human motion).")
    evaluate.add_argument("--checkpoint", default=None,
                          help="checkpoint file, or a run directory (its latest checkpoint)")
    evaluate.add_argument("--baseline", choices=("hold", "replay"), default=None,
                          help="evaluate this baseline instead of a checkpoint (needs --taskset and --out)")
    evaluate.add_argument("--group", type=parse_group, default=None,
                          help="with --baseline: only this group, '(verb, tool, object)' (default: every group)")
    evaluate.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                          help="with --baseline: EnvConfig override, dotted for nested fields (e.g. "
                               "reference.grasp_search.enabled=true); repeatable. A checkpoint runs in its own "
                               "training config")
    evaluate.add_argument("--out", default=None, help="write the result JSON here (default RUN_DIR/evaluation.json)")
    evaluate.add_argument("--overwrite", action="store_true",
                          help="replace --out even if it holds an evaluation on another task set")
    evaluate.add_argument("--taskset", default=None, help="task-set file (default: the one the policy trained on)")
    add_config_flags(evaluate, EvaluationConfig)
    evaluate.add_argument("--no-progress", action="store_true", help="no progress bar")
    evaluate.add_argument("--json", action="store_true", help="print the result JSON")
    evaluate.set_defaults(handler=evaluate_command)


def evaluate_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.evaluation_file import check_replaceable, write_evaluation
    from bidexhd.algorithms.run_lock import is_run_directory, run_dir_lock
    from bidexhd.tasks.fingerprint import taskset_fingerprint

    check_arguments(args)
    out, taskset = target(args)
    # into a run directory: its lock, so a training (or another evaluation) writing there refuses, or is refused
    with run_dir_lock(out.parent) if is_run_directory(out.parent) else nullcontext():
        # before the hours of evaluation, not after: refuse to replace a result of another task set
        check_replaceable(out, taskset, taskset_fingerprint(taskset), overwrite=args.overwrite)
        result = run_evaluation(args)
        write_evaluation(out, result, overwrite=args.overwrite)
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
    at = "" if result.get("policy") == "baseline" else f", iteration {result['iteration']}"
    print(f"{describe(result)}{at}, {result['episodes_per_task']} episodes per task")
    print_table(["split", "task", *keys], rows)
    if result["unseen"]:
        print(f"unseen ({' + '.join(result['unseen']['splits'])}) r2@0.1 = {result['unseen']['mean']['r2@0.1']:.3f}")
    print(f"wrote {out}")
    return 0


def target(args: argparse.Namespace) -> tuple[Path, str]:
    """(where the JSON goes, the task set the evaluation will run on); a checkpoint's task set must hold the tasks
    it trained on (the first refusal a user should see, ahead of one about the file --out would replace)."""
    if args.baseline:
        return Path(args.out), args.taskset
    from bidexhd.algorithms.checkpoint import load_checkpoint, resolve_checkpoint
    from bidexhd.algorithms.evaluate import policy_taskset, require_run_tasks, run_groups
    from bidexhd.algorithms.evaluation_file import EVALUATION_FILE, run_directory
    from bidexhd.tasks.taskset import TaskSet

    checkpoint = resolve_checkpoint(args.checkpoint)
    out = Path(args.out) if args.out else run_directory(checkpoint) / EVALUATION_FILE
    payload = load_checkpoint(checkpoint)
    taskset = args.taskset or policy_taskset(payload)
    require_run_tasks(checkpoint, payload, TaskSet.load(taskset), taskset, run_groups(payload))
    return out, taskset


def run_evaluation(args: argparse.Namespace) -> dict:
    settings = dataclasses.asdict(config_from_args(EvaluationConfig, args))
    if args.baseline:
        from bidexhd.algorithms.evaluate_baseline import evaluate_baseline
        from bidexhd.sim.env_config import EnvConfig, apply_overrides
        from bidexhd.utils.overrides import parse_overrides

        env_config = apply_overrides(EnvConfig(), parse_overrides(args.env))
        return evaluate_baseline(args.baseline, args.taskset, group=args.group, env_config=env_config,
                                 show_progress=not args.no_progress, **settings)
    from bidexhd.algorithms.policy_kinds import evaluate_checkpoint

    return evaluate_checkpoint(args.checkpoint, taskset=args.taskset, show_progress=not args.no_progress, **settings)


def check_arguments(args: argparse.Namespace) -> None:
    """One-line errors (ValueError) for flag combinations argparse cannot express."""
    if (args.checkpoint is None) == (args.baseline is None):
        raise ValueError("give exactly one of --checkpoint and --baseline" if args.checkpoint is None else
                         "--checkpoint and --baseline are mutually exclusive")
    if args.baseline and not args.taskset:
        raise ValueError(f"--baseline {args.baseline} needs --taskset (the task set to run it on)")
    if args.env and not args.baseline:
        raise ValueError("--env applies to --baseline only: a checkpoint is evaluated in its training env config")
    if args.baseline and not args.out:
        raise ValueError(f"--baseline {args.baseline} needs --out (a baseline has no run directory)")
    if args.group is not None and not args.baseline:
        raise ValueError("--group only applies with --baseline (a checkpoint is evaluated on its own groups)")
    if args.episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {args.episodes}")


def describe(result: dict) -> str:
    policy = result.get("policy", "teacher")
    if policy == "baseline":
        scope = f"{tuple(result['group'])}" if "group" in result else f"{len(result['groups'])} group(s)"
        return f"{result['algo']} baseline ({result['action_mode']} mode, zero actions) on {scope}"
    if policy == "teacher":
        return f"{result['algo']} teacher of {tuple(result['group'])}"
    source = f" of {result['teacher_algo']} teachers" if policy == "student" else ""
    return f"{policy} ({result['algo']}{source}, K = {result['k_future']}) of category '{result['category']}'"
