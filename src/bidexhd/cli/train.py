"""`bidexhd train teacher`: train one sub-task group's teacher (IPPO, centralised PPO or MAPPO)."""

from __future__ import annotations

import argparse

from bidexhd.cli import train_student
from bidexhd.cli.net_widths import parse_net
from bidexhd.cli.output import parse_group, print_json
from bidexhd.cli.run_dirs import writable_folder
from bidexhd.sim.mujoco_warnings import MujocoWarnings
from bidexhd.tasks.taskset import DEFAULT_TASKSET


def register(subparsers: argparse._SubParsersAction) -> None:
    train = subparsers.add_parser("train", help="train policies")
    commands = train.add_subparsers(dest="train_command", required=True)
    teacher = commands.add_parser(
        "teacher", help="train one sub-task group's teacher on its Train tasks",
        description="Train a BiDexHD teacher. Writes RUN_DIR/config.json, metrics.csv, tensorboard/, skrl/ and "
                    "checkpoints/iter_*.pt; Ctrl-C saves a checkpoint; --resume continues from the latest one.")
    teacher.add_argument("--taskset", default=DEFAULT_TASKSET, help="task-set file (`bidexhd tasks build`)")
    teacher.add_argument("--group", type=parse_group, default=("pour", "vessel", "vessel"),
                         help='sub-task group, e.g. "(pour, vessel, vessel)"')
    teacher.add_argument("--algo", choices=("ippo", "ppo", "mappo"), default="ippo",
                         help="ippo: per-hand learners (paper); ppo: one centralised learner; mappo: shared critic")
    teacher.add_argument("--num-envs", type=int, default=64, help="parallel worlds (paper: 15000)")
    teacher.add_argument("--iterations", type=int, default=None,
                         help="PPO iterations of `rollouts` (8) steps each (default 1000; on --resume: keep)")
    teacher.add_argument("--ablation", choices=("none", "no-stage1", "no-gc", "no-bonus"), default="none")
    teacher.add_argument("--optimizer", choices=("adam", "adamw"), default="adam",
                         help="adam (public code; default) or adamw (the paper's appendix)")
    teacher.add_argument("--checkpoint-interval", type=int, default=None,
                         help="iterations between checkpoints (default 500; 0: only at the end)")
    teacher.add_argument("--cpu-budget-minutes", type=float, default=None,
                         help="stop with a checkpoint once the run's CPU time (summed over resumes) reaches this")
    teacher.add_argument("--net", type=parse_net, default="paper",
                         help="MLP widths: paper (1024,1024,512,512), cpu (256,256,128), tiny (32,32) or 'a,b,...'")
    teacher.add_argument("--nthread", type=int, default=None, help="MuJoCo threads (default: all cores)")
    teacher.add_argument("--backend", choices=("cpu", "warp"), default=None,
                         help="physics: cpu (mujoco.rollout; default) or warp (MuJoCo Warp on --device; warp extra)")
    teacher.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                         help="EnvConfig override, e.g. episode_length=200 or reward.gate=or; repeatable")
    teacher.add_argument("--out", default=None,
                         help="run directory (default runs/teacher/<group>-<algo>-<ablation>-s<seed>)")
    teacher.add_argument("--resume", action="store_true", help="continue from the run directory's latest checkpoint")
    teacher.add_argument("--seed", type=int, default=0)
    teacher.add_argument("--device", default="cpu", help="torch device of the learner")
    teacher.add_argument("--torch-threads", type=int, default=1,
                         help="torch CPU threads (default 1: more fight MuJoCo's threads for cores; 0: torch's own)")
    teacher.add_argument("--no-progress", action="store_true", help="no progress bar")
    teacher.add_argument("--json", action="store_true", help="print the result as JSON")
    teacher.set_defaults(handler=teacher_command)
    train_student.register(commands)  # `train student` and `train bc`


def config_from_args(args: argparse.Namespace):
    from bidexhd.algorithms.teacher_config import TeacherConfig, parse_override

    net = parse_net(args.net) if isinstance(args.net, str) else args.net
    defaults = TeacherConfig()
    return TeacherConfig(
        algo=args.algo, taskset=args.taskset, group=args.group, num_envs=args.num_envs, nthread=args.nthread,
        iterations=args.iterations if args.iterations is not None else defaults.iterations,
        checkpoint_interval=(args.checkpoint_interval if args.checkpoint_interval is not None
                             else defaults.checkpoint_interval),
        cpu_budget_minutes=args.cpu_budget_minutes, hidden_sizes=net, ablation=args.ablation, seed=args.seed,
        optimizer=args.optimizer,
        device=args.device,
        torch_threads=args.torch_threads or None,
        env_overrides={**dict(parse_override(text) for text in args.env),
                       **({"backend": args.backend} if args.backend else {})})


def teacher_command(args: argparse.Namespace) -> int:
    from bidexhd.algorithms.distributed import init_distributed

    rank = init_distributed(args.device)  # under torchrun: the process group, before anything imports skrl
    from bidexhd.algorithms.train_teacher import resume_config, train_teacher

    config = config_from_args(args)
    default = f"runs/teacher/{config.group_name}-{config.algo}-{config.ablation}-s{config.seed}"
    out = writable_folder(args.out or default)
    if args.resume:
        saved = resume_config(out, iterations=args.iterations, checkpoint_interval=args.checkpoint_interval,
                              cpu_budget_minutes=args.cpu_budget_minutes)
        if saved is None:
            print(f"--resume: no checkpoint in {out} yet; starting a new run")
        else:
            config = saved
            print(f"resuming {out} ({config.algo}, group {config.group}); options other than --iterations, "
                  "--checkpoint-interval and --cpu-budget-minutes come from the checkpoint")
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
