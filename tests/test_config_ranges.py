"""Counts, sizes and intervals are checked where a config is built, naming the field (issue 15, item 4)."""

from __future__ import annotations

import dataclasses

import pytest

from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.cli.main import main
from bidexhd.errors import ArgumentError
from bidexhd.reproduce.config import PRESETS
from bidexhd.sim.env_config import EnvConfig


@pytest.mark.parametrize(("config", "field", "value"), [
    (TeacherConfig, "num_envs", 0), (TeacherConfig, "num_envs", -5), (TeacherConfig, "iterations", 0),
    (TeacherConfig, "checkpoint_interval", -1), (TeacherConfig, "nthread", 0),
    (TeacherConfig, "cpu_budget_minutes", -1.0), (TeacherConfig, "learning_rate", float("nan")),
    (TeacherConfig, "discount", 1.5), (TeacherConfig, "hidden_sizes", (64, 0)), (TeacherConfig, "num_envs", True),
    (StudentConfig, "num_points", 0), (StudentConfig, "mini_batches", 0), (StudentConfig, "expert_probability", 2.0),
    (StudentConfig, "cpu_budget_minutes", 0.0), (BCConfig, "batch_size", 0), (BCConfig, "settle_steps", -1),
    (EnvConfig, "episode_length", 0), (EnvConfig, "u", 0), (EnvConfig, "thresholds", ()),
    (EnvConfig, "object_noise", -0.1),
])
def test_out_of_range_fields_name_config_and_field(config, field, value):
    with pytest.raises(ArgumentError, match=rf"^{config.__name__}\.{field}: must") as info:
        config(**{field: value})
    assert info.value.field == field


@pytest.mark.parametrize("field", ["teacher_num_envs", "eval_episodes", "student_points"])
def test_reproduce_config_counts(field):
    with pytest.raises(ArgumentError, match=f"ReproduceConfig.{field}: must be at least 1, got 0"):
        dataclasses.replace(PRESETS["cpu"], **{field: 0})


def test_defaults_and_presets_pass():
    for config in (TeacherConfig(), StudentConfig(), BCConfig(), EnvConfig(), *PRESETS.values()):
        assert dataclasses.replace(config) == config


@pytest.mark.parametrize(("argv", "expected"), [
    (["train", "teacher", "--num-envs", "0"], "TeacherConfig.num_envs: must be at least 1, got 0"),
    (["train", "teacher", "--num-envs", "-5"], "TeacherConfig.num_envs: must be at least 1, got -5"),
    (["train", "teacher", "--iterations", "0"], "TeacherConfig.iterations: must be at least 1, got 0"),
    (["train", "teacher", "--checkpoint-interval", "-1"], "TeacherConfig.checkpoint_interval: must be at least 0"),
    (["train", "teacher", "--nthread", "0"], "TeacherConfig.nthread: must be at least 1, got 0"),
    (["train", "teacher", "--cpu-budget-minutes", "-3"], "TeacherConfig.cpu_budget_minutes: must be greater than 0"),
    (["train", "teacher", "--env", "episode_length=0"], "EnvConfig.episode_length: must be at least 1, got 0"),
    (["train", "bc", "--category", "lift", "--batch-size", "0"], "BCConfig.batch_size: must be at least 1, got 0"),
    (["train", "student", "--category", "lift", "--teachers", "x", "--num-points", "0"],
     "StudentConfig.num_points: must be at least 1"),
    (["evaluate", "--baseline", "hold", "--taskset", "t.npz", "--out", "o.json", "--episodes", "0"],
     "episodes must be at least 1"),
])
def test_cli_refuses_bad_numbers_in_one_line(tmp_path, monkeypatch, capsys, argv, expected):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"bidexhd: error: {expected}" or (err.startswith(f"bidexhd: error: {expected}")
                                                   and "\n" not in err)
    assert not list(tmp_path.iterdir())  # refused before anything was written
