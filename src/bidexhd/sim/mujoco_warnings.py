"""MuJoCo's warnings ("Nan, Inf or huge value in QACC ...") into a run's log file and a counter. MuJoCo's default
handler prints each to stderr and appends it to MUJOCO_LOG.TXT in the current directory; with a user handler
installed it does neither. Warnings raised inside `mujoco.rollout`'s threads reach the handler too (tested)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import mujoco


class MujocoWarnings:
    """While entered, MuJoCo's warnings are counted and, when `log_path` is given, appended to it with a time."""

    def __init__(self, log_path: str | Path | None = None):
        self.log_path = Path(log_path) if log_path is not None else None
        self.count = 0
        self.first: str | None = None
        self._lock = threading.Lock()
        self._previous: Any = None

    def __call__(self, message: str) -> None:
        with self._lock:
            self.count += 1
            self.first = self.first or message
            if self.log_path is not None:
                self.log_path.parent.mkdir(parents=True, exist_ok=True)
                with self.log_path.open("a") as log:
                    log.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} MuJoCo warning: {message.strip()}\n")

    def __enter__(self) -> MujocoWarnings:
        self._previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mju_user_warning(self._previous)

    def summary(self) -> str:
        """One line for the user, or '' when MuJoCo said nothing."""
        if not self.count:
            return ""
        where = f"; all in {self.log_path}" if self.log_path is not None else ""
        return f"MuJoCo warned {self.count} time(s) (first: {self.first.strip()}){where}"
