"""Replay validation: valid tasks pass, broken ones are flagged with the right reason; CLI commands."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import test_retarget as shared
from bidexhd.cli.main import main
from bidexhd.sim.replay import ReplayConfig, mark_tasks, validate_task, validate_taskset, write_reports
from bidexhd.sim.retarget import RetargetConfig
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import rotate

small_taskset, task, scene_for = shared.small_taskset, shared.task, shared.scene_for  # shared fixtures


def moved(task, key: str, offset) -> object:
    broken = copy.copy(task)
    broken.trajectory = {**task.trajectory, key: task.trajectory[key] + np.asarray(offset)}
    return broken


def test_valid_task_passes(small_taskset, task):
    report = validate_task(scene_for(small_taskset, task), task, small_taskset.assets)
    assert report.valid, report.reason
    assert report.frames == task.end - task.reference + 1
    assert report.palm_error_max < 0.01 and report.share_penetrating <= 0.05
    assert max(report.reference_gap.values()) < 0.03


def test_object_inside_the_hand_is_flagged_as_penetration(small_taskset, task):
    # The cylinder's centre at the left palm centre, every frame. The palm is not allowed to give way here
    # (by default it would, and the task would fail on reach instead).
    config = ReplayConfig(retarget=RetargetConfig(palm_avoids_collisions=False))
    assert validate_task(scene_for(small_taskset, task), task, small_taskset.assets, config).valid
    tr = task.trajectory
    centre = small_taskset.assets[task.object_mesh].surface_points.mean(axis=0)
    broken = copy.copy(task)
    broken.trajectory = {**tr, "object_pos": tr["left_palm_pos"] - rotate(tr["object_quat"], centre)}
    report = validate_task(scene_for(small_taskset, broken), broken, small_taskset.assets, config)
    assert not report.valid and report.reason.startswith("penetration: left hand"), report.reason
    assert "right" not in report.reason and report.max_penetration > 0.03 and report.share_penetrating == 1.0


def test_unreachable_palm_is_flagged_as_reach(small_taskset, task):
    broken = moved(task, "right_palm_pos", [1.0, 0.0, 0.0])  # past the floating wrist's 0.5 m slides
    report = validate_task(scene_for(small_taskset, broken), broken, small_taskset.assets)
    assert not report.valid and "reach: right palm misses its target in 100%" in report.reason, report.reason
    assert "left" not in report.reason and report.palm_error_median > 0.1


def test_mark_tasks_and_reports(small_taskset, task, tmp_path):
    broken = moved(task, "right_palm_pos", [1.0, 0.0, 0.0])
    broken.task_id = "broken"
    taskset = TaskSet("t", [task, broken], small_taskset.assets)
    reports = validate_taskset(taskset, show_progress=False)
    mark_tasks(taskset, reports)
    assert [t.valid for t in taskset.tasks] == [True, False]
    assert taskset.tasks[1].invalid_reason.startswith("replay (floating): reach: right palm")
    json_path, md_path = write_reports(reports, tmp_path, "t.floating", ReplayConfig())
    payload = json.loads(json_path.read_text())
    assert payload["valid"] == 1 and payload["reports"][1]["task_id"] == "broken"
    assert "| broken | no |" in md_path.read_text()


@pytest.fixture
def saved_taskset(small_taskset, task, tmp_path):
    broken = moved(task, "right_palm_pos", [1.0, 0.0, 0.0])
    broken.task_id = f"{task.task_id}-broken"
    path = tmp_path / "small.npz"
    TaskSet("small", [task, broken], small_taskset.assets).save(path)
    return path, task.task_id, broken.task_id


def test_validate_cli_marks_tasks_and_writes_reports(saved_taskset, tmp_path, capsys):
    path, good, bad = saved_taskset
    assert main(["tasks", "validate", str(path), "--report", str(tmp_path / "reports"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tasks"] == 2 and out["valid"] == 1
    assert out["invalid_reasons"] == {"reach: right palm": 1, "reach: right hand": 1}
    assert (tmp_path / "reports" / "small.floating.validation.md").exists()
    marked = TaskSet.load(path)
    assert marked.task(good).valid and not marked.task(bad).valid
    assert "reach: right palm" in marked.task(bad).invalid_reason


def test_render_cli_writes_a_gif(saved_taskset, tmp_path, capsys):
    path, good, _ = saved_taskset
    out = tmp_path / "replay.gif"
    assert main(["render", "--taskset", str(path), "--task", good, "--out", str(out), "--frames", "0:3",
                 "--width", "64", "--height", "48"]) == 0
    assert out.stat().st_size > 100 and "3 frames" in capsys.readouterr().out
    assert main(["render", "--taskset", str(path), "--task", good, "--out", str(tmp_path / "x.avi")]) == 2
    assert "unsupported video suffix" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["tasks", "validate"], ["render"]], ids=" ".join)
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--help"])
    assert exit_info.value.code == 0 and "usage: bidexhd" in capsys.readouterr().out


def test_tasks_whose_objects_start_at_their_reference_get_a_note(small_taskset, task):
    from bidexhd.sim.retarget import Retargeter

    scene = scene_for(small_taskset, task)
    result = Retargeter(scene, ReplayConfig().retarget).retarget(task)
    reports = [validate_task(scene, task, small_taskset.assets, ReplayConfig(stage1_distance=limit), result=result)
               for limit in (0.0, 10.0)]
    distances = reports[0].start_reference_distance
    adr = scene.left.object_qpos_adr
    assert distances["left"] == pytest.approx(
        np.linalg.norm(scene.initial_qpos[adr : adr + 3] - task.trajectory["object_pos"][task.reference]))
    assert min(distances.values()) > 0.0
    assert "stage 1 needs no manipulation" not in reports[0].notes
    assert "stage 1 needs no manipulation" in reports[1].notes
    assert reports[0].valid == reports[1].valid  # a note, never a reason
