"""Run-directory bookkeeping shared by DAgger students and the BC baseline (the teachers' conventions).

A run directory holds config.json, metrics.csv, tensorboard/ and checkpoints/iter_*.pt; a checkpoint carries
`policy` ("student" | "bc"), the run's config, the env configuration the students act in (as the teacher config
that produced it) and, per side, the policy with its observation normaliser, plus the optimiser.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import skrl
import torch

from bidexhd.algorithms.checkpoint import (
    latest_checkpoint,
    newest_loadable_checkpoint,
    restore_modules,
    set_rng_state,
)
from bidexhd.algorithms.run_log import EpisodeStats
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import Task, TaskSet

# fields a resumed run may change: it can be extended and checkpoint more or less often
RESUMABLE_CHANGES = ("iterations", "checkpoint_interval")


def open_run(run_dir: Path, config: Any, kind: str, resume: bool, writer: bool = True) -> dict | None:
    """The checkpoint to resume from (None: a fresh run); refuses to overwrite a run or resume another config.
    The run's `writer` (rank 0) sets aside newer checkpoints that do not load."""
    if latest_checkpoint(run_dir) is not None and not resume:
        raise ValueError(f"{run_dir} already holds checkpoints: pass --resume, or choose another --out")
    found = newest_loadable_checkpoint(run_dir, set_aside=writer) if resume else None
    if found is None:
        return None
    latest, checkpoint = found
    if checkpoint.get("policy", "teacher") != kind:
        raise ValueError(f"{latest}: field 'policy' is '{checkpoint.get('policy', 'teacher')}', not '{kind}'")
    ours, theirs = config.to_dict(), checkpoint["config"]
    different = [k for k in ours if k not in RESUMABLE_CHANGES and _plain(ours[k]) != _plain(theirs.get(k))]
    if different:
        raise ValueError(f"--resume with a different configuration ({', '.join(different)}); the checkpoint's "
                         f"config is used by `bidexhd train {kind} --resume`")
    return checkpoint


def resume_run_config(run_dir: str | Path, config_cls: type, **changes) -> Any:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    found = newest_loadable_checkpoint(run_dir)
    if found is None:
        return None
    config = config_cls.from_dict(found[1]["config"])
    return replace(config, **{k: v for k, v in changes.items() if v is not None and k in RESUMABLE_CHANGES})


def write_run_config(run_dir: Path, kind: str, config: Any, env_config: EnvConfig, tasks: list[Task],
                     **extra: Any) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(
        {kind: config.to_dict(), "env": asdict(env_config), "tasks": [t.task_id for t in tasks], **extra,
         "versions": {"skrl": skrl.__version__, "torch": torch.__version__}}, indent=2, default=list))


def checkpoint_modules(students: torch.nn.ModuleDict, optimizer: torch.optim.Optimizer) -> dict[str, dict]:
    return {**{side: {"policy": policy} for side, policy in students.items()}, "learner": {"optimizer": optimizer}}


def _plain(value: Any) -> Any:
    """JSON's view of a value (tuples and lists compare equal after a checkpoint round trip)."""
    return json.loads(json.dumps(value, default=list))


def category_groups(taskset: TaskSet, category: str, taskset_path: str | Path) -> list[tuple[str, str, str]]:
    """The sub-task groups of a category (verb), sorted; an error naming the task set if it has none."""
    groups = sorted({tuple(t.group) for t in taskset.tasks if t.category == category})
    if not groups:
        categories = sorted({t.category for t in taskset.tasks})
        raise ValueError(f"{taskset_path}: no tasks of category '{category}' (categories: {', '.join(categories)})")
    return groups


def group_tasks(taskset: TaskSet, groups: list[tuple[str, str, str]], split: str) -> list[Task]:
    return [t for g in groups for t in taskset.select(g, split)]


def restore_run(checkpoint: dict | None, modules: dict[str, dict], stats: EpisodeStats) -> tuple[int, int, float]:
    """Load a resumed run's modules, r1/r2 windows and RNGs (last: building the policies drew from them);
    (iteration to start from, env steps, wall seconds so far), zeros for a fresh run."""
    if checkpoint is None:
        return 0, 0, 0.0
    restore_modules(modules, checkpoint["modules"])
    stats.load_state_dict(checkpoint["stats"])
    set_rng_state(checkpoint["rng"])
    return checkpoint["iteration"], checkpoint["env_steps"], checkpoint["wall_s"]
