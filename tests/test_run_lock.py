"""One writer per run directory: a second process is refused with the holder named, kill -9 frees the directory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import bidexhd
from bidexhd.algorithms.run_lock import LOCK_FILE, RunDirectoryBusy, RunDirectoryError, run_dir_lock
from bidexhd.algorithms.train_teacher import train_teacher
from bidexhd.cli.main import main
from test_train_teacher import tiny_config, tiny_taskset_file

HOLD = ("import sys\nfrom bidexhd.algorithms.run_lock import run_dir_lock\n"
        "with run_dir_lock(sys.argv[1]):\n    print('held', flush=True)\n    sys.stdin.read()\n")


def hold_in_another_process(run_dir: Path) -> subprocess.Popen:
    """A second process that takes RUN_DIR's lock and keeps it until its stdin closes (or it is killed)."""
    env = {**os.environ, "PYTHONPATH": str(Path(bidexhd.__file__).parents[1])}
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(run_dir)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=env)
    assert holder.stdout.readline().strip() == "held"
    return holder


def test_a_second_writer_is_refused_naming_the_holder_until_the_holder_is_killed(tmp_path, capsys):
    run = tmp_path / "run"
    holder = hold_in_another_process(run)
    try:
        with pytest.raises(RunDirectoryBusy, match=rf"in use by pid {holder.pid} on .* since \d{{4}}-"):
            train_teacher(tiny_config(iterations=1), run, show_progress=False)
        args = ["train", "teacher", "--taskset", str(tiny_taskset_file()), "--group", "(pour, vessel, vessel)",
                "--num-envs", "2", "--nthread", "1", "--iterations", "1", "--net", "8,8", "--out", str(run),
                "--no-progress"]
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"pid {holder.pid}" in err and "choose another --out" in err
        assert not (run / "checkpoints").exists() and not (run / "metrics.csv").exists()  # nothing written
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the lock file still names the dead holder: a stale record, which does not block
    assert json.loads((run / LOCK_FILE).read_text())["pid"] == holder.pid
    result = train_teacher(tiny_config(iterations=1), run, show_progress=False)
    assert result.iteration == 1 and json.loads((run / LOCK_FILE).read_text())["pid"] == os.getpid()
    with run_dir_lock(run):  # and the finished run released it
        pass


def test_the_lock_is_held_for_the_block_only(tmp_path):
    # a second open of the lock file is refused even within one process
    with run_dir_lock(tmp_path / "run"), pytest.raises(RunDirectoryBusy, match=f"pid {os.getpid()}"), \
            run_dir_lock(tmp_path / "run"):
        pass
    with run_dir_lock(tmp_path / "run"):
        pass


def test_a_file_given_as_run_directory_is_a_one_line_error(tmp_path):
    (tmp_path / "file").write_text("not a directory")
    with pytest.raises(RunDirectoryError, match="is a file, not a run directory"), run_dir_lock(tmp_path / "file"):
        pass
