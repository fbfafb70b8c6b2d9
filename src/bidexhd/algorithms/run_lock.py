"""One writer per run directory: an OS lock on RUN_DIR/.lock, held for as long as a run writes there.

Two trainings with the same --out would interleave metrics.csv and overwrite each other's checkpoints, so every
writer (teacher, student and BC training, evaluation into a run directory) holds the lock. It is a `flock` on the
lock file: the kernel drops it when the holder's process ends in any way, kill -9 included, so a lock file left
by a dead process never blocks anyone; the pid, host, command and start time written into the file only serve
to name the holder in the refusal. Under torchrun only rank 0 writes the run directory, so only rank 0 locks it,
and every rank learns whether it succeeded (they must all stop together, or the others would wait forever).

flock on NFS is emulated with POSIX locks (Linux ≥ 2.6.12), which lock across clients too.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bidexhd.algorithms.distributed import SINGLE_PROCESS, DistributedContext

LOCK_FILE = ".lock"


class RunDirectoryBusy(RuntimeError):
    """Another process holds the run directory's lock; the message names it."""


class RunDirectoryError(ValueError):
    """The path given as a run directory cannot be one (a file, say)."""


@contextmanager
def run_dir_lock(run_dir: str | Path, rank: DistributedContext = SINGLE_PROCESS) -> Iterator[None]:
    """Hold RUN_DIR's lock (creating the directory) for the block; RunDirectoryBusy on every rank if taken."""
    run_dir = Path(run_dir)
    fd, refusal = None, None
    if rank.is_main:
        try:
            fd = _acquire(run_dir)
        except RunDirectoryBusy as busy:
            refusal = busy
    if rank.any_rank(refusal is not None):
        raise refusal or RunDirectoryBusy(f"{run_dir}: rank 0 could not lock the run directory")
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)  # closing the descriptor releases the flock


def is_run_directory(path: Path) -> bool:
    """Whether `path` looks like a run directory (a run wrote or locked it), not any folder an --out points into."""
    return any((path / name).exists() for name in ("checkpoints", "config.json", LOCK_FILE))


def _acquire(run_dir: Path) -> int:
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirectoryError(f"{run_dir}: is a file, not a run directory (choose another --out)")
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited across exec (PEP 446)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _read_holder(fd)
        os.close(fd)
        raise RunDirectoryBusy(f"{run_dir} is in use by {holder}; wait for it to end, or choose another --out") \
            from None
    holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv),
              "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(holder) + "\n").encode(), 0)
    return fd


def _read_holder(fd: int) -> str:
    """'pid P on HOST (COMMAND) since TIME', or a plain description if the holder had not written itself yet."""
    try:
        holder = json.loads(os.pread(fd, 4096, 0).decode())
        named = f"pid {holder['pid']} on {holder['host']} ({holder['command']}) since {holder['started']}"
    except (ValueError, KeyError, TypeError):  # taken an instant ago, its details not written yet
        return "another process"
    if holder["host"] == socket.gethostname() and not _alive(int(holder["pid"])):
        named += " (that process is gone: a child it forked still holds the lock)"
    return named


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True
