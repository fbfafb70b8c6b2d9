"""Every misuse ends in one line naming the file (or option) and the field, never a traceback (issue 15)."""

from __future__ import annotations

import struct
import zipfile

import numpy as np
import pytest
import torch

from bidexhd.algorithms.checkpoint import load_checkpoint, save_checkpoint
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.cli import main as cli
from bidexhd.cli.main import main
from bidexhd.demonstrations.format import load_demonstration, save_demonstration
from bidexhd.errors import CheckpointError, DemonstrationError, TaskSetError
from bidexhd.tasks.taskset import TaskSet
from factories import make_demo, suite_taskset_file


@pytest.fixture(scope="module")
def taskset_file():
    return suite_taskset_file(("pour", "vessel", "vessel"), pairs=1)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bidexhd: error: "), err
    assert "Traceback" not in err
    return lines[0]


def small_checkpoint(path):
    return save_checkpoint(path, {"agent": {"policy": torch.nn.Linear(3, 2)}}, config=TeacherConfig().to_dict(),
                           iteration=1, env_steps=8)


def test_a_file_where_out_wants_a_folder(tmp_path, capsys, taskset_file):
    (tmp_path / "run").write_text("I am a file")
    assert main(["train", "teacher", "--taskset", str(taskset_file), "--out", str(tmp_path / "run")]) == 2
    assert "run: field '--out': is a file, not a folder" in one_error_line(capsys)
    assert main(["train", "teacher", "--taskset", str(taskset_file), "--out", str(tmp_path / "run" / "x")]) == 2
    assert "which is a file" in one_error_line(capsys)
    assert (tmp_path / "run").read_text() == "I am a file"


@pytest.mark.parametrize(("content", "problem"), [
    (b"", "empty file (0 bytes)"),
    (b"hello, I am text", "not a PyTorch checkpoint (no zip archive)"),
])
def test_empty_or_text_checkpoint(tmp_path, capsys, content, problem):
    (tmp_path / "bad.pt").write_bytes(content)
    assert main(["evaluate", "--checkpoint", str(tmp_path / "bad.pt")]) == 2
    line = one_error_line(capsys)
    assert "bad.pt: field '<file>': " + problem in line


def test_truncated_and_bit_flipped_checkpoints(tmp_path):
    good = small_checkpoint(tmp_path / "good.pt")
    data = good.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or damaged"):
        load_checkpoint(tmp_path / "cut.pt")
    with zipfile.ZipFile(good) as archive:  # flip a bit inside a tensor's bytes: torch alone would load it
        info = next(i for i in archive.infolist() if i.filename.endswith("data/0"))
    flipped = bytearray(data)
    name_length, extra_length = struct.unpack_from("<HH", data, info.header_offset + 26)  # local header
    flipped[info.header_offset + 30 + name_length + extra_length + 1] ^= 0x10
    (tmp_path / "flip.pt").write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="fails its CRC-32 check"):
        load_checkpoint(tmp_path / "flip.pt")
    assert load_checkpoint(good)["iteration"] == 1


def test_checkpoint_missing_a_field(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"format": "bidexhd-teacher", "version": 1, "config": {}, "iteration": 3, "modules": {}}, path)
    with pytest.raises(CheckpointError, match=r"old\.pt: field 'env_steps': missing"):
        load_checkpoint(path)


def test_task_set_missing_an_array_names_file_and_array(tmp_path, capsys, taskset_file):
    with np.load(taskset_file) as data:
        arrays = {k: data[k] for k in data.files if k != "task0.offset"}
    np.savez(tmp_path / "cut.npz", **arrays)
    assert main(["tasks", "list", str(tmp_path / "cut.npz")]) == 2
    assert one_error_line(capsys).endswith("cut.npz: field 'task0.offset': array missing")


@pytest.mark.parametrize(("change", "field", "problem"), [
    (lambda a: a.update({"task0.tool_quat": a["task0.tool_quat"][:, :3]}), "task0.tool_quat", "shape"),
    (lambda a: a["task0.object_pos"].__setitem__((0, 0), np.nan), "task0.object_pos", "NaN or inf"),
    (lambda a: a.update({"asset0.visual_faces": a["asset0.visual_faces"].astype(float)}), "asset0.visual_faces",
     "dtype float64, expected integer"),
])
def test_task_set_arrays_are_checked(tmp_path, taskset_file, change, field, problem):
    with np.load(taskset_file) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(TaskSetError, match=problem) as info:
        TaskSet.load(tmp_path / "bad.npz")
    assert info.value.field == field


def test_text_file_as_task_set_or_demonstration(tmp_path):
    (tmp_path / "notes.npz").write_text("these are notes\n")
    with pytest.raises(TaskSetError, match=r"not a NumPy \.npz archive"):
        TaskSet.load(tmp_path / "notes.npz")
    with pytest.raises(DemonstrationError, match=r"not a NumPy \.npz archive"):
        load_demonstration(tmp_path / "notes.npz")


def test_zero_quaternion_is_reported_with_its_norm(tmp_path):
    demo = make_demo()
    demo.tool_quat[7] = 0.0
    with pytest.raises(DemonstrationError, match=r"frame 7 has norm 0\.0000, expected 1"):
        demo.validate()


@pytest.mark.parametrize(("meta", "arrays", "field"), [
    ({"fps": True}, {}, "meta.fps"),
    ({"fps": "30"}, {}, "meta.fps"),
    ({}, {"tool_pos": 1e200}, "tool_pos"),
    ({}, {"right_fingertips": -150.0}, "right_fingertips"),
])
def test_implausible_meta_and_positions(tmp_path, meta, arrays, field):
    demo = make_demo()
    demo.meta.update(meta)
    for key, value in arrays.items():
        getattr(demo, key)[3] = value
    with pytest.raises(DemonstrationError) as info:
        save_demonstration(demo, tmp_path / "x.npz")
    assert info.value.field == field and not list(tmp_path.iterdir())


def test_unexpected_errors_are_one_line_with_a_debug_hint(monkeypatch, capsys):
    def broken(args):
        raise IndexError("list index out of range")

    monkeypatch.setattr(cli, "build_parser", _parser_with(broken))
    assert main(["boom"]) == 2
    assert one_error_line(capsys) == ("bidexhd: error: IndexError: list index out of range "
                                      "(run with --debug for the traceback)")
    with pytest.raises(IndexError):
        main(["--debug", "boom"])
    monkeypatch.setenv("BIDEXHD_DEBUG", "1")
    with pytest.raises(IndexError):
        main(["boom"])


def test_os_errors_name_the_file(monkeypatch, capsys, tmp_path):
    def reads_a_folder(args):
        return open(tmp_path).read()

    monkeypatch.setattr(cli, "build_parser", _parser_with(reads_a_folder))
    assert main(["boom"]) == 2
    assert one_error_line(capsys) == f"bidexhd: error: {tmp_path}: Is a directory"


def test_ctrl_c_is_not_swallowed(monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", _parser_with(interrupted))
    with pytest.raises(KeyboardInterrupt):
        main(["boom"])


def _parser_with(handler):
    def build_parser():
        import argparse

        parser = argparse.ArgumentParser(prog="bidexhd")
        parser.add_argument("--debug", action="store_true")
        parser.add_argument("command")
        parser.set_defaults(handler=handler)
        return parser

    return build_parser
