"""What a training run records: moving averages of r1/r2 over finished episodes, metrics.csv and TensorBoard."""

from __future__ import annotations

import csv
import math
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import torch
from torch.utils.tensorboard import SummaryWriter

from bidexhd.algorithms.metrics_repair import repair_metrics


def metric_keys(thresholds: Sequence[float]) -> list[str]:
    return [f"{name}@{eps:g}" for eps in thresholds for name in ("r1", "r2")]


class EpisodeStats:
    """r1/r2 of the last `window` finished episodes per key (all tasks of the batch pooled)."""

    def __init__(self, keys: Sequence[str], window: int = 200):
        self.keys, self.window = list(keys), window
        self.values = {k: deque(maxlen=window) for k in self.keys}
        self.episodes = 0

    def add(self, episode: dict[str, torch.Tensor] | None) -> None:
        """Finished episodes from the env's info; those that began from a reference state (`reference_start`) are
        left out: r1/r2 measure episodes from the task's true initial state."""
        if not episode:
            return
        keep = ~episode["reference_start"] if "reference_start" in episode else None
        for key in self.keys:
            values = episode[key] if keep is None else episode[key][keep]
            self.values[key].extend(values.tolist())
        self.episodes += len(episode[self.keys[0]]) if keep is None else int(keep.sum())

    def means(self) -> dict[str, float]:
        """NaN until an episode has finished: 'no data yet', not 'zero success'."""
        return {k: (sum(v) / len(v) if v else math.nan) for k, v in self.values.items()}

    def state_dict(self) -> dict:
        return {"values": {k: list(v) for k, v in self.values.items()}, "episodes": self.episodes}

    def load_state_dict(self, state: dict) -> None:
        for key, values in state["values"].items():
            self.values[key] = deque(values, maxlen=self.window)
        self.episodes = state["episodes"]


class RunLog:
    """metrics.csv (one row per iteration, appended across resumes) and our TensorBoard scalars.

    `start` is the iteration training resumes from and `start_step` its env-step count: rows after it (written
    after the last checkpoint of a run that crashed) and torn lines are dropped (`metrics_repair.py`), so every
    iteration appears once, and TensorBoard drops the crashed run's scalars past `start_step` (purge_step).
    `extra` columns (a student's imitation error, say) follow the common ones."""

    def __init__(self, run_dir: Path, keys: Sequence[str], start: int = 0, extra: Sequence[str] = (),
                 start_step: int = 0):
        self.columns = ["iteration", "env_steps", "wall_s", "episodes", *keys, "mean_reward", "env_fps", "fps",
                        "blowups", *extra]
        path = run_dir / "metrics.csv"
        if path.exists() and path.stat().st_size:
            repair_metrics(path, self.columns, start)
        fresh = not path.exists() or path.stat().st_size == 0
        self._file = path.open("a", newline="")
        self._csv = csv.DictWriter(self._file, self.columns)
        if fresh:
            self._csv.writeheader()
        self.writer = SummaryWriter(str(run_dir / "tensorboard"), purge_step=start_step + 1 if start else None)

    def row(self, values: dict[str, float], terms: dict[str, dict[str, float]]) -> None:
        self._csv.writerow({k: _fmt(values[k]) for k in self.columns})
        self._file.flush()
        step = int(values["env_steps"])
        for key in self.columns[3:]:
            if not math.isnan(values[key]):
                group = "metrics" if "@" in key or key == "episodes" else "train"
                self.writer.add_scalar(f"{group}/{key}", values[key], step)
        for term, sides in terms.items():
            for side, value in sides.items():
                self.writer.add_scalar(f"reward_terms/{term}/{side}", value, step)

    def close(self) -> None:
        self._file.close()
        self.writer.close()


def _fmt(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return "" if math.isnan(value) else f"{value:.6g}"
