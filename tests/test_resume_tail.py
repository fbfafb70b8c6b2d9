"""Resume after a power cut: torn and NUL-padded metrics.csv lines, a truncated latest checkpoint, TensorBoard."""

from __future__ import annotations

import csv
import time
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from bidexhd.algorithms.checkpoint import latest_checkpoint
from bidexhd.algorithms.metrics_repair import repair_metrics
from bidexhd.algorithms.skrl_writer import ResumedSkrlWriter
from bidexhd.algorithms.train_teacher import resume_config, train_teacher
from test_train_teacher import tiny_config

COLUMNS = ["iteration", "env_steps", "r1@0.1"]


def scalar_steps(log_dir: Path, tag: str) -> list[int]:
    events = EventAccumulator(str(log_dir))  # applies TensorBoard's purges, as its UI does
    events.Reload()
    return [event.step for event in events.Scalars(tag)]


def test_repair_keeps_whole_rows_up_to_the_resume_point_once_each_in_order(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_bytes(b"iteration,env_steps,r1@0.1\r\n1,16,0.5\r\n2,32,\r\n1,16,0.25\r\n3,48,0.5\r\n"
                     b"x,64,0.1\r\n4,64\r\n5,80,0.5\r\n" + b"\0" * 40 + b"\r\n6,9")
    assert repair_metrics(path, COLUMNS, resume_iteration=4) == 5  # non-numeric, short, past it, NUL, torn
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["iteration"], r["r1@0.1"]) for r in rows] == [("1", "0.25"), ("2", ""), ("3", "0.5")]
    assert b"\0" not in path.read_bytes() and not list(tmp_path.glob(".*tmp*"))


def test_resume_skips_a_truncated_checkpoint_and_cleans_a_torn_metrics_tail(tmp_path, capsys):
    run = tmp_path / "run"
    train_teacher(tiny_config(iterations=2), run, show_progress=False)
    newest = latest_checkpoint(run)
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])  # a crash mid-write of the disk
    with (run / "metrics.csv").open("ab") as f:
        f.write(b"3,48,1.0,0,,,")  # torn: the power went mid-row
        f.write(b"\0" * 64)  # the file's size reached the disk, its data did not
    config = resume_config(run, iterations=3)  # reads the previous, good checkpoint's config
    capsys.readouterr()
    result = train_teacher(config, run, resume=True, show_progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "iter_0000002.pt" in err[0] and "does not load" in err[0]
    assert result.iteration == 3 and result.env_steps == 3 * 2 * 8  # resumed from iteration 1
    assert (run / "checkpoints" / "iter_0000002.pt.corrupt").exists()  # set aside, not deleted
    assert sorted(p.name for p in (run / "checkpoints").glob("iter_*.pt")) == [
        "iter_0000001.pt", "iter_0000002.pt", "iter_0000003.pt"]
    with (run / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["iteration"] for r in rows] == ["1", "2", "3"] and b"\0" not in (run / "metrics.csv").read_bytes()
    # iteration 2 was logged by both runs; TensorBoard shows it once, from the resumed run
    assert scalar_steps(run / "tensorboard", "train/fps") == [16, 32, 48]


def test_a_resumed_skrl_writer_purges_the_crashed_runs_steps_past_the_checkpoint(tmp_path):
    from skrl.utils.tensorboard import SummaryWriter

    crashed = SummaryWriter(str(tmp_path))
    for step, value in [(8, 1.0), (16, 2.0), (24, 3.0)]:  # checkpoint at step 8, crash after 24
        crashed.add_scalar(tag="loss", value=value, timestep=step)
    crashed.close()
    # readers order a folder's events files by name, which starts with the creation second: in real use the
    # resumed run starts seconds after the crashed one at least
    time.sleep(1.1)
    resumed = ResumedSkrlWriter(str(tmp_path), purge_step=9)
    for step, value in [(16, 20.0), (24, 30.0), (32, 40.0)]:
        resumed.add_scalar(tag="loss", value=value, timestep=step)
    resumed.close()
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    assert [(e.step, e.value) for e in events.Scalars("loss")] == [(8, 1.0), (16, 20.0), (24, 30.0), (32, 40.0)]


def test_a_student_run_shares_the_resume_repair_and_evaluate_refuses_a_task_set_without_its_tasks(tmp_path, capsys):
    from bidexhd.algorithms.train_student import resume_student_config, train_student
    from bidexhd.cli.main import main
    from test_dagger import student_config
    from test_evaluation_file import taskset_with_other_ids

    run = tmp_path / "student"
    train_student(student_config(iterations=2), run, show_progress=False)
    latest_checkpoint(run).write_bytes(b"PK\x03\x04")  # a zip header and nothing else
    with (run / "metrics.csv").open("ab") as f:
        f.write(b"\0" * 32)
    capsys.readouterr()
    result = train_student(resume_student_config(run, iterations=3), run, resume=True, show_progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "skipped checkpoint" in err[0] and "iter_0000002.pt" in err[0]
    with (run / "metrics.csv").open(newline="") as f:
        assert result.iteration == 3 and [r["iteration"] for r in csv.DictReader(f)] == ["1", "2", "3"]
    assert main(["evaluate", "--checkpoint", str(run), "--taskset", str(taskset_with_other_ids()),
                 "--episodes", "1", "--nthread", "1", "--no-progress"]) == 2
    assert "lacks 2 of the 2 tasks" in capsys.readouterr().err and not (run / "evaluation.json").exists()
