"""The reproduction plan: its stages, done-markers, resuming after an interruption; the quickstart end to end."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.cli.main import main
from bidexhd.reproduce.config import PRESETS, preset
from bidexhd.reproduce.plan import build_plan, check_same_config, is_done, run_plan

GROUPS = (("lift", "utensil", "shape"), ("lift", "vessel", "figure"), ("pour", "vessel", "vessel"))


def test_the_paper_plan_has_every_table1_row_and_students_after_their_teachers(tmp_path):
    stages = build_plan(PRESETS["paper"], tmp_path, groups=GROUPS)
    names = [s.name for s in stages]
    trained = [s for s in stages if s.kind in ("teacher", "student", "bc")]
    assert len([s for s in trained if s.kind == "teacher"]) == 3 * 5  # 5 teacher rows per group
    assert sorted(s.name for s in trained if s.kind == "student") == [
        f"student/{c}-{a}-k{k}" for c in ("lift", "pour") for a, k in
        [("ippo", 0), ("ippo", 1), ("ippo", 2), ("ippo", 5), ("ppo", 5)]]
    assert sorted(s.name for s in trained if s.kind == "bc") == ["bc/lift", "bc/pour"]
    for stage in trained:  # every trained run is evaluated right after it
        assert names[names.index(stage.name) + 1] == f"evaluate/{stage.name}"
    lift = next(s for s in stages if s.name == "student/lift-ppo-k5")
    assert lift.settings["teachers"] == tuple(str(tmp_path / "teachers" / f"{'_'.join(g)}-ppo-none")
                                              for g in GROUPS[:2])
    for teacher in lift.settings["teachers"]:
        assert names.index(f"teacher/{teacher.rsplit('/', 1)[1]}") < names.index(lift.name)
    teacher = stages[0].settings
    assert (teacher["num_envs"], teacher["hidden_sizes"]) == (15000, (1024, 1024, 512, 512))
    assert teacher["env_overrides"]["include_targets"] is False  # the paper's o_t: no target offsets, no stage flag
    assert not any(key.startswith("assist.") for key in teacher["env_overrides"])  # the paper's physics throughout
    assert lift.settings["num_envs"] == 5000 and lift.settings["num_points"] == 512
    report = stages[-1]
    baselines = [s for s in stages if s.kind == "baseline"]
    assert [s.settings["baseline"] for s in baselines] == ["hold", "replay"]
    assert all(s.settings["group"] is None for s in baselines)  # several groups: every group of the task set
    assert report.kind == "report" and report.settings["runs"] == (
        [str(s.run_dir) for s in trained] + [str(s.run_dir / "evaluation.json") for s in baselines])
    assert PRESETS["cpu"].teacher_num_envs == 64 and "cpu" in preset("cpu").name


def test_the_cpu_plan_helps_its_teachers_over_half_their_steps(tmp_path):
    config = replace(PRESETS["cpu"], teacher_iterations=100)
    teacher = next(s for s in build_plan(config, tmp_path, groups=GROUPS) if s.kind == "teacher").settings
    assert {k: v for k, v in teacher["env_overrides"].items() if k.startswith("assist.")} == {
        "assist.gravity": 0.0, "assist.friction": 3.0, "assist.steps": 100 * 8 // 2}
    env = TeacherConfig(taskset="x.npz", env_overrides=teacher["env_overrides"]).env_config()
    assert env.assist.scales(0) == (0.0, 3.0) and env.assist.scales(400) == (1.0, 1.0)


def test_the_quickstart_teacher_is_the_residual_recipe_and_its_replay_uses_the_same_references(tmp_path):
    from bidexhd.reproduce.quickstart import BUDGETS, quickstart_stages

    stages = quickstart_stages(BUDGETS["small"], tmp_path)
    teacher = next(s for s in stages if s.kind == "teacher").settings
    config = TeacherConfig(taskset="x.npz", **{k: v for k, v in teacher.items() if k not in ("taskset",)})
    env = config.env_config()
    assert config.init_std == 0.2 and config.rollouts == 32 and env.action_mode == "residual"
    assert env.reference.grasp_approach == "preshape" and env.reference.grasp_search.enabled
    assert env.reference.grasp_search.starts == 8  # grasps chosen over the evaluation's reset noise too
    assert env.reward.scales.action == 2.0 and env.assist.scales(0) == (1.0, 1.0)  # no physics assist
    replay = next(s for s in stages if s.kind == "baseline" and s.settings["baseline"] == "replay").settings
    assert replay["env_overrides"] == {k: v for k, v in teacher["env_overrides"].items() if k != "action_mode"}
    assert PRESETS["cpu"].teacher_init_std == TeacherConfig().init_std  # the CPU preset keeps the paper's teacher


def test_run_plan_marks_stages_done_and_resumes_after_an_interruption(tmp_path, capsys):
    config = replace(PRESETS["cpu"], groups=GROUPS[:1], teacher_rows=(("ippo", "none"),),
                     student_teacher_algos=("ippo",), k_values=(5,), bc=False)
    stages = build_plan(config, tmp_path)
    assert [s.kind for s in stages] == ["teacher", "evaluate", "student", "evaluate", "baseline", "baseline",
                                        "report"]
    calls, interrupt = [], {"student"}

    def runner(stage, show_progress):
        calls.append(stage.name)
        return stage.kind not in interrupt  # the student stage is "interrupted" on the first pass

    runners = dict.fromkeys(("teacher", "student", "bc", "evaluate", "baseline", "report"), runner)
    assert run_plan(stages, tmp_path, runners, show_progress=False) is False
    assert calls == [s.name for s in stages[:3]]
    assert [is_done(tmp_path, s) for s in stages] == [True, True, False, False, False, False, False]
    assert "interrupted in student/lift-ippo-k5" in capsys.readouterr().out
    calls.clear()
    interrupt.clear()
    assert run_plan(stages, tmp_path, runners, show_progress=False) is True
    assert calls == [s.name for s in stages[2:]]  # finished stages are not run again
    printed = capsys.readouterr().out
    assert "[1/7] teacher/lift_utensil_shape-ippo-none: done already" in printed and "[7/7] report" in printed
    marker = json.loads((tmp_path / "done" / "student__lift-ippo-k5.json").read_text())
    assert marker["stage"] == "student/lift-ippo-k5" and marker["wall_s"] >= 0


def test_a_plan_folder_refuses_another_configuration(tmp_path):
    check_same_config(tmp_path, PRESETS["cpu"])
    check_same_config(tmp_path, PRESETS["cpu"])  # the same one resumes
    with pytest.raises(ValueError, match="teacher_iterations"):
        check_same_config(tmp_path, replace(PRESETS["cpu"], teacher_iterations=1))
    with pytest.raises(ValueError, match="students need"):
        replace(PRESETS["cpu"], teacher_rows=(("ppo", "none"),))


def test_reproduce_dry_run_lists_the_stages(tmp_path, capsys):
    from test_train_teacher import tiny_taskset_file

    assert main(["reproduce", "--config", "cpu", "--taskset", str(tiny_taskset_file()), "--out", str(tmp_path),
                 "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "teacher/pour_vessel_vessel-ippo-no-bonus" in printed and "bc/pour" in printed and "report" in printed
    assert not (tmp_path / "done").exists()


@pytest.mark.slow
def test_tiny_quickstart_runs_the_whole_pipeline_and_resumes(tmp_path, capsys):
    out = tmp_path / "quickstart"
    assert main(["quickstart", "--budget", "tiny", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    for index, stage in enumerate(["tasks", "validate", "teacher/", "evaluate/teacher/", "student/",
                                   "evaluate/student/", "baseline/hold", "baseline/replay", "report"], start=1):
        assert f"[{index}/9] {stage}" in printed
    html = out / "report" / "report.html"
    assert f"report: {html}" in printed and html.is_file()
    markdown = (out / "report" / "report.md").read_text()
    assert "Quickstart budget 'tiny'" in markdown
    lines = markdown.splitlines()
    from bidexhd.reproduce.quickstart import BUDGETS

    residual = ", residual (ours: demo-guided)" if BUDGETS["tiny"].action_mode == "residual" else ""
    for row in ("BiDexHD-IPPO", "BiDexHD-IPPO+DAgger", "hold-still baseline", "replay baseline (zero residual)"):
        name = row + (residual if row.startswith("BiDexHD") else "")
        line = next(line for line in lines if line.startswith(f"| {name} |"))  # rows that ran, with numbers
        assert any(ch.isdigit() for ch in line.split("|")[2]), line
    assert not any(line.startswith("| BC |") for line in lines)  # rows that did not run are not tabled
    assert "Not run" in markdown and "BC" in next(line for line in lines if "Not run" in line)
    assert 'src="data:video/mp4;base64,' in html.read_text()  # the rollout videos
    assert main(["quickstart", "--budget", "tiny", "--out", str(out), "--no-progress"]) == 0
    assert capsys.readouterr().out.count("done already") == 9
