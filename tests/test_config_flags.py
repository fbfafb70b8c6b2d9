"""Flags generated from the config dataclasses: the fields are the only place defaults and help live."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from dataclasses import dataclass
from typing import Literal

import pytest

from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.evaluation_config import EvaluationConfig
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.cli.config_flags import (
    FlagSpec,
    add_config_flags,
    config_from_args,
    field_default,
    field_docs,
    given_fields,
    given_values,
)
from bidexhd.cli.main import build_parser
from bidexhd.cli.report import REPORT_SKIP
from bidexhd.cli.tasks import BUILD_SKIP
from bidexhd.cli.train import config_from_args as teacher_config_from_args
from bidexhd.cli.train_student import bc_config_from_args, student_config_from_args
from bidexhd.cli.validate import REPLAY_SKIP
from bidexhd.errors import ArgumentError
from bidexhd.report.build import ReportOptions
from bidexhd.reproduce.plan import Stage
from bidexhd.reproduce.runners import RUNNERS
from bidexhd.sim.bench_config import BenchConfig
from bidexhd.sim.replay import ReplayConfig
from bidexhd.tasks.config import TaskBuildConfig

COMMANDS = {("train", "teacher"): TeacherConfig, ("train", "student"): StudentConfig, ("train", "bc"): BCConfig}
GENERATED = {**{command: (cls, ()) for command, cls in COMMANDS.items()},
             ("tasks", "build"): (TaskBuildConfig, BUILD_SKIP), ("tasks", "validate"): (ReplayConfig, REPLAY_SKIP),
             ("evaluate",): (EvaluationConfig, ()), ("bench", "env"): (BenchConfig, ()),
             ("report",): (ReportOptions, REPORT_SKIP)}
"""Every command whose flags come from a config: (the config, its fields without a flag)."""
REQUIRED = {("train", "student"): ["--category", "lift", "--teachers", "runs/a"],
            ("train", "bc"): ["--category", "lift"]}


def subparser(command: tuple[str, ...]) -> argparse.ArgumentParser:
    parser = build_parser()
    for name in command:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    if hasattr(parser, "ensure_flags"):
        parser.ensure_flags()
    return parser


@pytest.mark.parametrize("command", GENERATED, ids=" ".join)
def test_every_field_flag_has_the_fields_default_and_docstring(command):
    (cls, skip), parser = GENERATED[command], subparser(command)
    actions = {a.dest: a for a in parser._actions}
    docs = field_docs(cls)
    flagged = [f for f in dataclasses.fields(cls) if f.name in actions and f.name not in skip]
    assert len(flagged) >= len(dataclasses.fields(cls)) - len(skip) - 1  # BC's nested retarget settings have none
    for field in flagged:
        action = actions[field.name]
        assert action.default == field_default(field), field.name
        assert action.help.replace("%%", "%") == docs[field.name], field.name


def test_docstrings_are_read_from_the_source_including_base_classes():
    docs = field_docs(BCConfig)
    assert docs["num_envs"].startswith("Worlds of the rollouts that measure r1/r2")  # BC's own, not the base's
    assert docs["k_future"].startswith("Future object positions")  # inherited from ImitationConfig
    assert "\n" not in docs["hidden_sizes"] and "  " not in docs["hidden_sizes"]


def test_bc_defaults_are_the_configs_they_once_drifted_from():
    args = build_parser().parse_args(["train", "bc", "--category", "lift"])
    assert args.num_envs == BCConfig().num_envs == 32
    assert "--checkpoint-interval" in subparser(("train", "bc")).format_help()
    assert "(default: 50)" in " ".join(subparser(("train", "bc")).format_help().split())


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_no_flags_give_the_default_config(command):
    args = build_parser().parse_args([*command, *REQUIRED.get(command, [])])
    build = {"teacher": teacher_config_from_args, "student": student_config_from_args,
             "bc": bc_config_from_args}[command[1]]
    extra = {"category": "lift", "teachers": ("runs/a",)} if command[1] == "student" else (
        {"category": "lift"} if command[1] == "bc" else {})
    assert build(args) == dataclasses.replace(COMMANDS[command](), **extra)
    assert given_fields(args) == set(extra)


def test_existing_flag_spellings_still_parse():
    args = build_parser().parse_args(["train", "teacher", "--group", "(lift, vessel, figure)", "--net", "tiny",
                                      "--env", "episode_length=12", "--env", "reward.gate=or", "--backend", "cpu",
                                      "--torch-threads", "0", "--nthread", "none", "--iterations", "3"])
    config = teacher_config_from_args(args)
    assert config.group == ("lift", "vessel", "figure") and config.hidden_sizes == (32, 32)
    assert config.env_overrides == {"episode_length": 12, "reward.gate": "or", "backend": "cpu"}
    assert config.torch_threads is None and config.nthread is None and config.iterations == 3
    assert given_values(args, ("iterations", "checkpoint_interval")) == {"iterations": 3}
    bc = bc_config_from_args(build_parser().parse_args(
        ["train", "bc", "--category", "lift", "--group", "(lift, vessel, figure)", "--group", "lift,utensil,shape"]))
    assert bc.groups == (("lift", "vessel", "figure"), ("lift", "utensil", "shape"))


@dataclass(kw_only=True)
class Example:
    mode: Literal["fast", "slow"] = "fast"
    """How to run."""
    sizes: tuple[int, ...] = (1, 2)
    """Any number of sizes."""
    pair: tuple[float, float] = (0.5, 1.5)
    """Exactly two numbers."""
    limit: int | None = 4
    """A limit; none for no limit (100% of it)."""
    verbose: bool = False
    """Print more."""
    name: str = "x"
    """A name."""


def example_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="example")
    add_config_flags(parser, Example, {"name": FlagSpec(flag="--title")})
    return parser


def test_types_map_to_argparse_forms():
    args = example_parser().parse_args(["--mode", "slow", "--sizes", "3", "4", "5", "--pair", "1", "2",
                                        "--limit", "none", "--verbose", "--title", "y"])
    assert config_from_args(Example, args) == Example(mode="slow", sizes=(3, 4, 5), pair=(1.0, 2.0), limit=None,
                                                      verbose=True, name="y")
    assert config_from_args(Example, example_parser().parse_args(["--no-verbose"])) == Example()
    assert "100% of it" in example_parser().format_help()  # a % in a docstring does not break the help


@pytest.mark.parametrize("argv", [["--mode", "medium"], ["--pair", "1"], ["--limit", "many"]])
def test_bad_values_are_refused_naming_the_flag(argv, capsys):
    with pytest.raises(SystemExit):
        example_parser().parse_args(argv)
    assert argv[0] in capsys.readouterr().err


def test_a_field_without_a_docstring_is_an_error():
    @dataclass
    class Undocumented:
        count: int = 1

    with pytest.raises(TypeError, match=r"Undocumented\.count has no docstring"):
        add_config_flags(argparse.ArgumentParser(), Undocumented)


@pytest.mark.parametrize("cls", [TeacherConfig, StudentConfig, BCConfig])
def test_saved_configs_with_an_unknown_key_are_refused_by_name(cls):
    saved = cls().to_dict()
    assert cls.from_dict(saved) == cls()
    with pytest.raises(ArgumentError, match=r"^run/checkpoint\.pt\.learning_rat: is not a field of "):
        cls.from_dict({**saved, "learning_rat": 1e-3}, "run/checkpoint.pt")


def test_a_reproduce_stage_with_an_unknown_key_is_refused_by_name(tmp_path):
    stage = Stage("student/lift-ippo-k5", "student", tmp_path, {"category": "lift", "num_point": 128})
    with pytest.raises(ArgumentError,
                       match=r"reproduce stage student/lift-ippo-k5\.num_point: is not a field of StudentConfig"):
        RUNNERS["student"](stage, False)
    assert not any(tmp_path.iterdir())  # refused before the run started


def test_the_config_modules_load_only_when_their_command_runs():
    code = ("import sys; from bidexhd.cli.main import build_parser; build_parser(); "
            "print(sorted(m for m in sys.modules if m.endswith('_config') or m in ('torch', 'mujoco')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "torch" not in out and "bidexhd.algorithms.teacher_config" not in out, out


def test_commands_without_config_flags_build_the_default_configs():
    """`tasks build`, `tasks validate`, `evaluate` and `bench env` with no flags: the configs' defaults, and one
    flag changes its own field only."""
    parser = build_parser()
    tasks_build = parser.parse_args(["tasks", "build"])
    assert config_from_args(TaskBuildConfig, tasks_build, skip=BUILD_SKIP, seed=0) == TaskBuildConfig()
    validate = parser.parse_args(["tasks", "validate", "x.npz", "--palm-error", "0.05", "--segment", "all"])
    assert config_from_args(ReplayConfig, validate, skip=REPLAY_SKIP) == ReplayConfig(palm_error_threshold=0.05,
                                                                                       segment="all")
    assert config_from_args(EvaluationConfig, parser.parse_args(["evaluate"])) == EvaluationConfig()
    bench = config_from_args(BenchConfig, parser.parse_args(["bench", "env", "--num-envs", "4", "8"]))
    assert bench == BenchConfig(num_envs=(4, 8))
    groups = parser.parse_args(["tasks", "build", "--group", "(pour, vessel, vessel)", "--group", "lift,vessel,figure"])
    assert groups.groups == (("pour", "vessel", "vessel"), ("lift", "vessel", "figure"))
