"""Train one category's student by DAgger from its teachers: `train_student(config, run_dir)`.

The run directory follows the teachers' layout (config.json, metrics.csv with the same r1/r2 columns plus the
imitation error, tensorboard/, checkpoints/iter_*.pt); `--resume` continues from the latest checkpoint. The loop
itself is `bidexhd.algorithms.dagger.run_dagger`.
"""

from __future__ import annotations

from pathlib import Path

from bidexhd.algorithms.dagger import run_dagger
from bidexhd.algorithms.run_dir import resume_run_config
from bidexhd.algorithms.runner import TrainResult
from bidexhd.algorithms.student_config import StudentConfig


def train_student(config: StudentConfig, run_dir: str | Path, *, resume: bool = False,
                  show_progress: bool = True) -> TrainResult:
    return run_dagger(config, run_dir, resume=resume, show_progress=show_progress)


def resume_student_config(run_dir: str | Path, **changes) -> StudentConfig | None:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    return resume_run_config(run_dir, StudentConfig, **changes)
