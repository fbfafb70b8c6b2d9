"""The bookkeeping that closes each iteration and the whole run, shared by the teacher and student loops:
the metrics row pooled over ranks, periodic and final checkpoints (rank 0 writes them), the stop decision."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from bidexhd.algorithms.checkpoint import checkpoint_path
from bidexhd.algorithms.distributed import DistributedContext
from bidexhd.algorithms.run_log import EpisodeStats


def pooled_row(rank: DistributedContext, stats: EpisodeStats, finished: list[dict], *, completed: int,
               env_steps: int, wall_s: float, steps: int, blowups: int, env_time: float, elapsed: float) -> dict:
    """The metrics.csv columns every loop writes after iteration `completed`. Every rank's `finished` episodes
    enter `stats` first, so all ranks hold the same r1/r2; `steps` (this rank's env steps of the iteration),
    blow-ups and throughputs add up over the ranks."""
    for episode in rank.gathered(finished):
        stats.add(episode)
    totals = rank.summed({"blowups": blowups, "env_fps": steps / max(env_time, 1e-9),
                          "fps": steps / max(elapsed, 1e-9)})
    return {"iteration": completed, "env_steps": env_steps, "wall_s": wall_s, "episodes": stats.episodes,
            **stats.means(), "blowups": int(totals["blowups"]), "env_fps": totals["env_fps"], "fps": totals["fps"]}


def final_checkpoint(rank: DistributedContext, run_dir: Path, completed: int, saved: Path | None,
                     save: Callable[[int], Path], interrupted: bool) -> Path:
    """Save iteration `completed` unless the loop just did; every rank returns the path rank 0 wrote."""
    if interrupted and rank.is_main:
        print(f"stopped: checkpoint at iteration {completed}")
    if not rank.is_main:
        saved = checkpoint_path(run_dir, completed)
    elif saved is None or saved != checkpoint_path(run_dir, completed):
        saved = save(completed)
    if not interrupted:  # after an interrupt the ranks may stand at different steps: a barrier could hang
        rank.barrier()
    return saved


def end_iteration(rank: DistributedContext, interval: int, completed: int, saved: Path | None,
                  save: Callable[[int], Path], stop_requested: bool) -> tuple[Path | None, bool]:
    """(latest checkpoint, stop now?) after iteration `completed`: rank 0 saves every `interval` iterations
    (0: never), and a stop asked on any rank stops all of them at the same iteration."""
    if rank.is_main and interval > 0 and completed % interval == 0:
        saved = save(completed)
    return saved, rank.any_rank(stop_requested)


def close_all(*resources) -> None:
    """Close the progress bar, run log and env of a loop (None entries are skipped)."""
    for resource in resources:
        if resource is not None:
            resource.close()
