"""`bidexhd train student` (DAgger from a category's teachers) and `bidexhd train bc` (the BC baseline)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from bidexhd.cli.net_widths import parse_student_net
from bidexhd.cli.output import parse_group, print_json
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.tasks.taskset import DEFAULT_TASKSET


def _common(parser: argparse.ArgumentParser) -> None:
    """Options students and BC share: the observation, the run directory, the machine."""
    parser.add_argument("--category", required=True, help="task category (verb), e.g. lift")
    parser.add_argument("--k-future", type=int, choices=(0, 1, 2, 5), default=5,
                        help="future object positions in the observation (0 masks them)")
    parser.add_argument("--num-points", type=int, default=512, help="points per object cloud (paper: 512)")
    parser.add_argument("--point-noise", type=float, default=0.002, help="std (m) of the cloud's Gaussian noise")
    parser.add_argument("--net", type=parse_student_net, default="cpu",
                        help="head MLP: paper (1024,1024,512,512,512,256,256), cpu (512,512,256), tiny or 'a,b,...'")
    parser.add_argument("--num-envs", type=int, default=64, help="parallel worlds")
    parser.add_argument("--iterations", type=int, default=None, help="training iterations (on --resume: keep)")
    parser.add_argument("--checkpoint-interval", type=int, default=None,
                        help="iterations between checkpoints (default 100; 0: only at the end)")
    parser.add_argument("--nthread", type=int, default=None, help="MuJoCo threads (default: all cores)")
    parser.add_argument("--out", default=None, help="run directory")
    parser.add_argument("--resume", action="store_true", help="continue from the run directory's latest checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch CPU threads (0: torch's own)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def register(commands: argparse._SubParsersAction) -> None:
    student = commands.add_parser(
        "student", help="distil a category's teachers into a point-cloud student (DAgger)",
        description="Train one category's student by DAgger: the students act, each env's teacher labels. Writes "
                    "RUN_DIR/config.json, metrics.csv, tensorboard/ and checkpoints/iter_*.pt; Ctrl-C saves a "
                    "checkpoint; --resume continues from the latest one.")
    _common(student)
    student.add_argument("--teachers", nargs="+", required=True, metavar="RUN_DIR",
                         help="teacher run directories of the category's groups (IPPO, MAPPO or PPO)")
    student.add_argument("--taskset", default=None, help="task-set file (default: the first teacher's)")
    student.add_argument("--loss", choices=("mse", "huber"), default="mse")
    student.add_argument("--expert-probability", type=float, default=0.05,
                         help="chance that an env executes its teacher's action at a step (paper: 0.05)")
    student.set_defaults(handler=student_command)

    bc = commands.add_parser(
        "bc", help="behaviour cloning from replayed demonstrations (the paper's BC baseline)",
        description="Retarget a category's Train demonstrations, replay the joint trajectories in the simulator to "
                    "collect (observation, action) pairs (RUN_DIR/bc_dataset.npz), and clone them; the run directory "
                    "has the students' layout and `bidexhd evaluate` accepts it.")
    _common(bc)
    bc.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (`bidexhd tasks build`)")
    bc.add_argument("--group", dest="groups", type=parse_group, action="append", default=[],
                    help='restrict to this sub-task group, e.g. "(lift, vessel, figure)"; repeatable')
    bc.add_argument("--settle-steps", type=int, default=25, help="steps the replay holds the first frame")
    bc.add_argument("--rollouts", type=int, default=8,
                    help="control steps of the BC policy per iteration that measure r1/r2 (0: none)")
    bc.add_argument("--batch-size", type=int, default=256, help="samples per side per gradient step")
    bc.add_argument("--loss", choices=("mse", "huber"), default="mse")
    bc.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                    help="EnvConfig override, e.g. episode_length=200; repeatable")
    bc.set_defaults(handler=bc_command)


def student_config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.student_config import StudentConfig

    defaults = StudentConfig()
    return StudentConfig(
        category=args.category, teachers=tuple(args.teachers), k_future=args.k_future, num_points=args.num_points,
        point_noise=args.point_noise, taskset=args.taskset, num_envs=args.num_envs, nthread=args.nthread,
        iterations=args.iterations if args.iterations is not None else defaults.iterations,
        checkpoint_interval=(args.checkpoint_interval if args.checkpoint_interval is not None
                             else defaults.checkpoint_interval),
        hidden_sizes=parse_student_net(args.net) if isinstance(args.net, str) else args.net, loss=args.loss,
        expert_probability=args.expert_probability, seed=args.seed, device=args.device,
        torch_threads=args.torch_threads or None)


def student_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.distributed import init_distributed

    rank = init_distributed(args.device)  # under torchrun: the process group, before anything imports skrl
    from bidexhd.algorithms.train_student import resume_student_config, train_student

    config = student_config_from_args(args)
    out = writable_folder(args.out or f"runs/student/{config.category}-k{config.k_future}-s{config.seed}")
    if args.resume:
        config = _resumed(out, resume_student_config(out, iterations=args.iterations,
                                                     checkpoint_interval=args.checkpoint_interval), config)
    result = train_student(config, out, resume=args.resume, show_progress=not args.no_progress)
    if not rank.is_main:  # rank 0 reports for the whole run
        return 130 if result.interrupted else 0
    return report(result, args.json)


def bc_config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.bc_config import BCConfig
    from bidexhd.algorithms.teacher_config import parse_override

    defaults = BCConfig()
    return BCConfig(
        category=args.category, groups=tuple(args.groups), taskset=args.taskset, k_future=args.k_future,
        num_points=args.num_points, point_noise=args.point_noise, settle_steps=args.settle_steps,
        env_overrides=dict(parse_override(text) for text in args.env), num_envs=args.num_envs, rollouts=args.rollouts,
        nthread=args.nthread, iterations=args.iterations if args.iterations is not None else defaults.iterations,
        batch_size=args.batch_size, loss=args.loss,
        hidden_sizes=parse_student_net(args.net) if isinstance(args.net, str) else args.net,
        checkpoint_interval=(args.checkpoint_interval if args.checkpoint_interval is not None
                             else defaults.checkpoint_interval),
        seed=args.seed, device=args.device, torch_threads=args.torch_threads or None)


def bc_command(args: argparse.Namespace) -> int:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:  # every rank would write the same run directory
        raise ValueError("`train bc` runs in one process: start it without torchrun")
    from bidexhd.algorithms.train_bc import resume_bc_config, train_bc

    config = bc_config_from_args(args)
    out = writable_folder(args.out or f"runs/bc/{config.category}-k{config.k_future}-s{config.seed}")
    if args.resume:
        config = _resumed(out, resume_bc_config(out, iterations=args.iterations,
                                                checkpoint_interval=args.checkpoint_interval), config)
    return report(train_bc(config, out, resume=args.resume, show_progress=not args.no_progress), args.json)


def _resumed(out: Path, saved, config):
    if saved is None:
        print(f"--resume: no checkpoint in {out} yet; starting a new run")
        return config
    print(f"resuming {out}; options other than --iterations and --checkpoint-interval come from the checkpoint")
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
