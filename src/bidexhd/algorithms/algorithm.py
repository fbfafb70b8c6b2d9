"""What the training runner (`runner.py`) asks of a learning algorithm: the skrl teachers (IPPO, PPO, MAPPO),
DAgger students and the BC baseline each implement it, and so can a new one without touching the runner.

The runner owns the run (seeds, run directory, resume, the loop, stopping, checkpoints, metrics); an algorithm
owns what learns and what it acts in. Each iteration the runner calls `act` and steps `view` with its actions
`rollouts` times, handing every transition to `process_step`, then calls `update` (before the steps instead
when `update_first`); `modules` is what a checkpoint saves and a resume restores.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

from bidexhd.algorithms.distributed import DistributedContext
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig


@dataclass(frozen=True)
class RunSetup:
    """What an algorithm is built with, beside its config: where the run stands and writes."""

    rank: DistributedContext
    run_dir: Path
    seed: int
    """This rank's seed (the run's seed on rank 0): its exploration, point sampling and resets."""
    resumed: bool
    """Whether the run continues from a checkpoint (its modules are restored after the algorithm is built)."""
    show_progress: bool


class Algorithm(Protocol):
    kind: ClassVar[str]
    """The run's kind: config.json's key of the config, a checkpoint's `policy`, `bidexhd train <kind>`."""
    columns: ClassVar[tuple[str, ...]]
    """metrics.csv columns of its own (returned by `update`), after the common ones."""
    progress: ClassVar[dict[str, str]]
    """Progress-bar label -> one of `columns`, shown beside fps and r1/r2."""
    update_first: ClassVar[bool]
    """Learn before the iteration's steps: BC learns from a fixed dataset and its steps only measure the policy."""

    env: BimanualEnv | None
    """The env whose finished episodes give r1/r2 (the runner closes it); None: no steps (`rollouts` 0)."""
    view: Any
    """What `act`'s actions step: `env` or an adapter around it (the skrl teachers' per-hand views)."""
    env_config: EnvConfig
    task_ids: list[str]
    task_digests: dict[str, str]
    """{task_id: content digest} of `task_ids` (`tasks/fingerprint.py`): checkpoints refuse other versions of them."""
    rollouts: int
    """Control steps of every env per iteration."""

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        """{owner: {name: module with state_dict}}: what a checkpoint holds, restored on resume."""

    def run_info(self) -> dict[str, Any]:
        """config.json entries of its own."""

    def checkpoint_fields(self) -> dict[str, Any]:
        """Checkpoint fields of its own (what evaluation needs to rebuild the policy)."""

    def start(self, iteration: int) -> None:
        """Begin at `iteration` (after a resume restored the modules and RNGs): reset the env."""

    def act(self, timestep: int) -> Any:
        """The actions to step `view` with (called under torch.no_grad)."""

    def process_step(self, timestep: int, actions: Any, transition: tuple) -> None:
        """Take the step of `actions`: `view.step`'s (observations, rewards, terminated, truncated, info)."""

    def update(self) -> dict[str, float]:
        """Learn from the iteration; its `columns` for metrics.csv (averaged over the ranks by the runner)."""


class AlgorithmClass(Protocol):
    """An Algorithm's class: its kind is known before it is built (a resume checks the checkpoint's first)."""

    kind: str

    def __call__(self, config: Any, setup: RunSetup) -> Algorithm: ...
