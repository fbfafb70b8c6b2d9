"""What each kind of plan stage runs: the teacher, student and BC trainers, evaluation, the report.

Training stages always pass resume=True: a run directory without checkpoints starts fresh, one with
checkpoints (an interrupted stage) continues from its latest. Configs are built from the stage's values by the
trainers' own config classes (imported when a stage runs), refusing a key that is not one of their fields.
"""

from __future__ import annotations

import importlib

from bidexhd.algorithms.evaluation_file import EVALUATION_FILE, write_evaluation
from bidexhd.algorithms.run_lock import run_dir_lock
from bidexhd.reproduce.plan import Runner, Stage
from bidexhd.utils.config_checks import config_from_mapping


def train_teacher_stage(stage: Stage, show_progress: bool) -> bool:
    from bidexhd.algorithms.teacher_config import TeacherConfig
    from bidexhd.algorithms.train_teacher import train_teacher

    config = config_from_mapping(TeacherConfig, stage.settings, f"reproduce stage {stage.name}")
    result = train_teacher(config, stage.run_dir, resume=True, show_progress=show_progress)
    return not result.interrupted


def _contract_stage(config_module: str, config_class: str, train_module: str, train_function: str) -> Runner:
    def run(stage: Stage, show_progress: bool) -> bool:
        config_type = getattr(importlib.import_module(config_module), config_class)
        train = getattr(importlib.import_module(train_module), train_function)
        config = config_from_mapping(config_type, stage.settings, f"reproduce stage {stage.name}")
        return not train(config, stage.run_dir, resume=True, show_progress=show_progress).interrupted

    return run


train_student_stage = _contract_stage("bidexhd.algorithms.student_config", "StudentConfig",
                                      "bidexhd.algorithms.train_student", "train_student")
train_bc_stage = _contract_stage("bidexhd.algorithms.bc_config", "BCConfig", "bidexhd.algorithms.train_bc", "train_bc")


def evaluate_stage(stage: Stage, show_progress: bool) -> bool:
    from bidexhd.algorithms.policy_kinds import evaluate_checkpoint

    with run_dir_lock(stage.run_dir):
        result = evaluate_checkpoint(stage.run_dir, episodes=stage.settings["episodes"],
                                     nthread=stage.settings["nthread"], show_progress=show_progress)
        write_evaluation(stage.run_dir / EVALUATION_FILE, result)
    return True


def baseline_stage(stage: Stage, show_progress: bool) -> bool:
    from bidexhd.algorithms.evaluate_baseline import evaluate_baseline
    from bidexhd.sim.env_config import EnvConfig, apply_overrides

    s = stage.settings
    with run_dir_lock(stage.run_dir):
        result = evaluate_baseline(s["baseline"], s["taskset"], group=s["group"], episodes=s["episodes"],
                                   nthread=s["nthread"], seed=s["seed"],
                                   env_config=apply_overrides(EnvConfig(), s["env_overrides"]),
                                   show_progress=show_progress)
        write_evaluation(stage.run_dir / EVALUATION_FILE, result)
    return True


def report_stage(stage: Stage, show_progress: bool) -> bool:
    from bidexhd.report.build import ReportOptions, build_report

    files = build_report(stage.settings["runs"], stage.run_dir, ReportOptions(
        budget=stage.settings["budget"], rollouts=stage.settings["rollouts"], show_progress=show_progress))
    print(f"report: {files.html}")
    return True


RUNNERS: dict[str, Runner] = {"teacher": train_teacher_stage, "student": train_student_stage, "bc": train_bc_stage,
                              "evaluate": evaluate_stage, "baseline": baseline_stage, "report": report_stage}
