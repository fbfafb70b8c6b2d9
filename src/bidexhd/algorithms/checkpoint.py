"""Teacher checkpoints: one `.pt` file of tensors and plain containers, loadable with `weights_only=True`.

Layout: format, version, config (TeacherConfig as a dict), iteration, env_steps, wall_s, modules
({agent: {module: state_dict}}: policy, value, optimizer, preprocessors, scheduler), rng (torch, numpy,
Python), stats (the running r1/r2 windows). Files are written to a temporary name and renamed, so a crash
never leaves a half-written checkpoint under the final name.
"""

from __future__ import annotations

import os
import random
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bidexhd.algorithms.checkpoint_file import FORMAT, VERSION, checked_payload, read_checkpoint_file
from bidexhd.errors import CheckpointError

_NAME = re.compile(r"iter_(\d+)\.pt$")


def checkpoint_path(run_dir: str | Path, iteration: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"iter_{iteration:07d}.pt"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    found = _checkpoints(run_dir)
    return found[0] if found else None


def _checkpoints(run_dir: str | Path) -> list[Path]:
    """RUN_DIR/checkpoints/iter_*.pt, newest first."""
    found = [(int(m.group(1)), p) for p in (Path(run_dir) / "checkpoints").glob("iter_*.pt")
             if (m := _NAME.search(p.name))]
    return [p for _, p in sorted(found, reverse=True)]


def newest_loadable_checkpoint(run_dir: str | Path, *, set_aside: bool = False) -> tuple[Path, dict] | None:
    """(path, payload) of the run's newest checkpoint that loads; None if none does.

    A newer one that does not load (truncated by a crash or a full disk, say) is skipped; with `set_aside` (the
    run directory's writer, about to resume) it is renamed to `*.corrupt`, kept for inspection, and a line on
    stderr says which file and why: a resume never starts from it, and a later save of that iteration is not
    mistaken for it."""
    for path in _checkpoints(run_dir):
        try:
            return path, load_checkpoint(path)
        except Exception as error:  # torch.load fails in many ways on a damaged file
            if set_aside:
                aside = path.with_name(path.name + ".corrupt")
                os.replace(path, aside)
                reason = str(error).split(". ")[0] or type(error).__name__  # torch appends paragraphs of advice
                print(f"skipped checkpoint {path} (renamed to {aside.name}): it does not load ({reason})",
                      file=sys.stderr)
    return None


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a run directory (its latest checkpoint)."""
    path = Path(path)
    if path.is_dir():
        latest = latest_checkpoint(path)
        if latest is None:
            raise FileNotFoundError(f"{path}: no checkpoints/iter_*.pt in this run directory")
        return latest
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    return path


def rng_state() -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"torch": torch.get_rng_state(), "python": random.getstate(),
            "numpy": {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "cached_gaussian": float(cached)}}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(_tuples(state["python"]))
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list | tuple) else value


def save_checkpoint(path: str | Path, modules: dict[str, dict[str, Any]], **fields: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "version": VERSION, **fields, "rng": rng_state(),
               "modules": {uid: {name: m.state_dict() for name, m in named.items()} for uid, named in modules.items()}}
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The payload of a checkpoint file (or a run directory's latest); CheckpointError names what is wrong."""
    file = resolve_checkpoint(path)
    return checked_payload(file, read_checkpoint_file(file))


def restore_modules(modules: dict[str, dict[str, Any]], states: dict[str, dict[str, Any]]) -> None:
    for uid, named in modules.items():
        for name, module in named.items():
            if name not in states.get(uid, {}):
                raise ValueError(f"checkpoint has no '{uid}/{name}' (was it written by another algorithm?)")
            try:
                module.load_state_dict(states[uid][name])
            except (RuntimeError, KeyError, TypeError, ValueError) as error:  # shapes of another network
                problem = str(error).splitlines()[0] if str(error) else type(error).__name__
                raise CheckpointError("checkpoint", f"modules.{uid}.{name}", problem) from None
