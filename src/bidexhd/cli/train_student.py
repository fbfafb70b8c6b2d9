"""`bidexhd train student` (DAgger from a category's teachers) and `bidexhd train bc` (the BC baseline)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from bidexhd.algorithms.resumable import RESUMABLE_CHANGES
from bidexhd.cli.config_flags import (
    FlagSpec,
    add_config_flags,
    config_from_args,
    flag_names,
    given_values,
    threads_or_default,
)
from bidexhd.cli.net_widths import parse_student_net
from bidexhd.cli.output import parse_group, print_json
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.utils.overrides import parse_override

IMITATION_FLAGS = {
    "category": FlagSpec(required=True),
    "hidden_sizes": FlagSpec(flag="--net", parse=parse_student_net, metavar="NET"),
    "torch_threads": FlagSpec(parse=threads_or_default),
}
"""Where a student or BC flag differs from its field: its name or how its value is written."""
STUDENT_FLAGS = {**IMITATION_FLAGS, "teachers": FlagSpec(required=True, metavar="RUN_DIR")}
BC_FLAGS = {**IMITATION_FLAGS, "groups": FlagSpec(flag="--group", parse=parse_group, repeat=True,
                                                  metavar='"(VERB, TOOL, OBJECT)"'),
            "env_overrides": FlagSpec(flag="--env", parse=parse_override, repeat=True, metavar="KEY=VALUE")}
BC_SKIP = ("retarget",)
"""BC config fields without a flag: the retargeting settings are nested (set them in a reproduce config)."""
RESUMED_FLAGS = RESUMABLE_CHANGES
"""The config fields a `--resume` takes from the command line; the others come from the checkpoint."""


def _run_flags(parser: argparse.ArgumentParser) -> None:
    """Flags of the run rather than the config: where it goes, resuming, output."""
    parser.add_argument("--out", default=None, help="run directory")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the run directory's latest checkpoint; of the config flags only "
                             f"{flag_names(RESUMED_FLAGS, IMITATION_FLAGS)} change it")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def register(commands: argparse._SubParsersAction) -> None:
    student = ("distil a category's teachers into a point-cloud student (DAgger)",
               "Train one category's student by DAgger: the students act, each env's teacher labels. Writes "
               "RUN_DIR/config.json, metrics.csv, tensorboard/ and checkpoints/iter_*.pt; Ctrl-C saves a checkpoint; "
               "--resume continues from the latest one.", add_student_flags, student_command)
    bc = ("behaviour cloning from replayed demonstrations (the paper's BC baseline)",
          "Retarget a category's Train demonstrations, replay the joint trajectories in the simulator to collect "
          "(observation, action) pairs (RUN_DIR/bc_dataset.npz), and clone them; the run directory has the "
          "students' layout and `bidexhd evaluate` accepts it.", add_bc_flags, bc_command)
    for name, (help_text, description, add_flags, handler) in {"student": student, "bc": bc}.items():
        parser = commands.add_parser(name, help=help_text, description=description)
        parser.defer(add_flags)
        parser.set_defaults(handler=handler)


def with_k_choices(specs: dict[str, FlagSpec]) -> dict[str, FlagSpec]:
    """`specs` with --k-future limited to the horizons the student observation supports."""
    from bidexhd.sim.student_observations import K_CHOICES

    return {**specs, "k_future": FlagSpec(choices=K_CHOICES)}


def add_student_flags(student: argparse.ArgumentParser) -> None:
    from bidexhd.algorithms.student_config import StudentConfig

    add_config_flags(student, StudentConfig, with_k_choices(STUDENT_FLAGS))
    _run_flags(student)


def add_bc_flags(bc: argparse.ArgumentParser) -> None:
    from bidexhd.algorithms.bc_config import BCConfig

    add_config_flags(bc, BCConfig, with_k_choices(BC_FLAGS), skip=BC_SKIP)
    _run_flags(bc)


def student_config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.student_config import StudentConfig

    return config_from_args(StudentConfig, args)


def student_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.distributed import init_distributed

    rank = init_distributed(args.device)  # under torchrun: the process group, before anything imports skrl
    from bidexhd.algorithms.train_student import resume_student_config, train_student

    config = student_config_from_args(args)
    out = writable_folder(args.out or f"runs/student/{config.category}-k{config.k_future}-s{config.seed}")
    if args.resume:
        config = _resumed(out, resume_student_config(out, **given_values(args, RESUMED_FLAGS)), config)
    result = train_student(config, out, resume=args.resume, show_progress=not args.no_progress)
    if not rank.is_main:  # rank 0 reports for the whole run
        return 130 if result.interrupted else 0
    return report(result, args.json)


def bc_config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.bc_config import BCConfig

    return config_from_args(BCConfig, args, skip=BC_SKIP)


def bc_command(args: argparse.Namespace) -> int:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:  # every rank would write the same run directory
        raise ValueError("`train bc` runs in one process: start it without torchrun")
    from bidexhd.algorithms.train_bc import resume_bc_config, train_bc

    config = bc_config_from_args(args)
    out = writable_folder(args.out or f"runs/bc/{config.category}-k{config.k_future}-s{config.seed}")
    if args.resume:
        config = _resumed(out, resume_bc_config(out, **given_values(args, RESUMED_FLAGS)), config)
    return report(train_bc(config, out, resume=args.resume, show_progress=not args.no_progress), args.json)


def _resumed(out: Path, saved, config):
    if saved is None:
        print(f"--resume: no checkpoint in {out} yet; starting a new run")
        return config
    print(f"resuming {out}; options other than {flag_names(RESUMED_FLAGS, IMITATION_FLAGS)} come from the checkpoint")
    return saved


def report(result, as_json: bool) -> int:
    summary = {"run_dir": str(result.run_dir), "checkpoint": str(result.checkpoint), "iteration": result.iteration,
               "env_steps": result.env_steps, "interrupted": result.interrupted, "metrics": result.metrics}
    if as_json:
        print_json(summary)
    else:
        state = "interrupted" if result.interrupted else "finished"
        print(f"{state} at iteration {result.iteration} ({result.env_steps} env steps); checkpoint {result.checkpoint}")
        print("  " + "  ".join(f"{k}={v:.3f}" for k, v in result.metrics.items()))
    return 130 if result.interrupted else 0
