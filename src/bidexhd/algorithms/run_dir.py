"""A training run's directory, for every kind of run: the checkpoint a resume starts from and config.json.

A run directory holds config.json, metrics.csv, tensorboard/ and checkpoints/iter_*.pt. A checkpoint carries
`policy` (the run's kind: "teacher", "student" or "bc"; files written before students existed have none and
are teachers') and the run's config; a resume refuses another kind or a config that differs in more than
`resumable.RESUMABLE_CHANGES`.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from bidexhd.algorithms.checkpoint import latest_checkpoint, newest_loadable_checkpoint
from bidexhd.algorithms.resumable import changed_fields, resumable
from bidexhd.utils.provenance import machine_record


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
    different = changed_fields(config.to_dict(), checkpoint["config"])
    if different:
        raise ValueError(f"--resume with a different configuration ({', '.join(different)}); the checkpoint's "
                         f"config is used by `bidexhd train {kind} --resume`")
    return checkpoint


def resume_run_config(run_dir: str | Path, config_cls: type, **changes) -> Any:
    """The config of the run's latest checkpoint with `changes` (RESUMABLE_CHANGES, None = keep); None if none."""
    found = newest_loadable_checkpoint(run_dir)
    if found is None:
        return None
    return replace(config_cls.from_dict(found[1]["config"]), **resumable(changes))


def write_run_config(run_dir: Path, kind: str, config: Any, env: dict[str, Any], tasks: list[str],
                     **extra: Any) -> None:
    """config.json: the run's config under its kind, the env configuration it trains in, its tasks, `extra`
    entries of the algorithm and where it ran (`provenance.machine_record`: commit, CPU, library versions)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(
        {kind: config.to_dict(), "env": env, "tasks": tasks, **extra,
         "machine": machine_record()}, indent=2, default=list))
