"""`bidexhd train teacher`: train one sub-task group's teacher (IPPO, centralised PPO or MAPPO)."""

from __future__ import annotations

import argparse

from bidexhd.algorithms.resumable import RESUMABLE_CHANGES
from bidexhd.cli import train_student
from bidexhd.cli.config_flags import (
    DeferredFlagsParser,
    FlagSpec,
    add_config_flags,
    flag_names,
    given_values,
    threads_or_default,
)
from bidexhd.cli.config_flags import config_from_args as config_from_args_of
from bidexhd.cli.net_widths import parse_net
from bidexhd.cli.output import parse_group, print_json
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.sim.mujoco_warnings import MujocoWarnings
from bidexhd.utils.overrides import parse_override

TEACHER_FLAGS = {
    "group": FlagSpec(parse=parse_group, metavar='"(VERB, TOOL, OBJECT)"'),
    "hidden_sizes": FlagSpec(flag="--net", parse=parse_net, metavar="NET"),
    "env_overrides": FlagSpec(flag="--env", parse=parse_override, repeat=True, metavar="KEY=VALUE"),
    "torch_threads": FlagSpec(parse=threads_or_default),
}
"""Where a teacher flag differs from its field: its name or how its value is written."""
RESUMED_TEACHER_FLAGS = RESUMABLE_CHANGES
"""The config fields a `--resume` takes from the command line; the others come from the checkpoint."""


def register(subparsers: argparse._SubParsersAction) -> None:
    train = subparsers.add_parser("train", help="train policies")
    commands = train.add_subparsers(dest="train_command", required=True, parser_class=DeferredFlagsParser)
    teacher = commands.add_parser(
        "teacher", help="train one sub-task group's teacher on its Train tasks",
        description="Train a BiDexHD teacher. Writes RUN_DIR/config.json, metrics.csv, tensorboard/, skrl/ and "
                    "checkpoints/iter_*.pt; Ctrl-C saves a checkpoint; --resume continues from the latest one.")
    teacher.defer(add_teacher_flags)
    teacher.set_defaults(handler=teacher_command)
    train_student.register(commands)  # `train student` and `train bc`


def add_teacher_flags(teacher: argparse.ArgumentParser) -> None:
    from bidexhd.algorithms.teacher_config import TeacherConfig

    add_config_flags(teacher, TeacherConfig, TEACHER_FLAGS)
    teacher.add_argument("--backend", choices=("cpu", "warp"), default=None,
                         help="physics: cpu (mujoco.rollout; default) or warp (MuJoCo Warp on --device; warp extra); "
                              "short for --env backend=...")
    teacher.add_argument("--out", default=None,
                         help="run directory (default runs/teacher/<group>-<algo>-<ablation>-s<seed>)")
    teacher.add_argument("--resume", action="store_true",
                         help="continue from the run directory's latest checkpoint; of the config flags only "
                              f"{flag_names(RESUMED_TEACHER_FLAGS, TEACHER_FLAGS)} change it")
    teacher.add_argument("--no-progress", action="store_true", help="no progress bar")
    teacher.add_argument("--json", action="store_true", help="print the result as JSON")


def config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.teacher_config import TeacherConfig

    overrides = {**args.env_overrides, **({"backend": args.backend} if args.backend else {})}
    return config_from_args_of(TeacherConfig, args, env_overrides=overrides)


def teacher_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.distributed import init_distributed

    rank = init_distributed(args.device)  # under torchrun: the process group, before anything imports skrl
    from bidexhd.algorithms.train_teacher import resume_config, train_teacher

    config = config_from_args(args)
    default = f"runs/teacher/{config.group_name}-{config.algo}-{config.ablation}-s{config.seed}"
    out = writable_folder(args.out or default)
    if args.resume:
        saved = resume_config(out, **given_values(args, RESUMED_TEACHER_FLAGS))
        if saved is None:
            print(f"--resume: no checkpoint in {out} yet; starting a new run")
        else:
            config = saved
            print(f"resuming {out} ({config.algo}, group {config.group}); options other than "
                  f"{flag_names(RESUMED_TEACHER_FLAGS, TEACHER_FLAGS)} come from the checkpoint")
    with MujocoWarnings(out / "mujoco.log") as warnings:
        result = train_teacher(config, out, resume=args.resume, show_progress=not args.no_progress)
    if warnings.count:
        print(warnings.summary())
    if not rank.is_main:  # rank 0 reports for the whole run
        return 130 if result.interrupted else 0
    summary = {"run_dir": str(result.run_dir), "checkpoint": str(result.checkpoint), "iteration": result.iteration,
               "env_steps": result.env_steps, "interrupted": result.interrupted, "metrics": result.metrics}
    if args.json:
        print_json(summary)
    else:
        state = "interrupted" if result.interrupted else "finished"
        print(f"{state} at iteration {result.iteration} ({result.env_steps} env steps); "
              f"checkpoint {result.checkpoint}")
        print("  " + "  ".join(f"{k}={v:.3f}" for k, v in result.metrics.items()))
    return 130 if result.interrupted else 0
