"""The training runner on its own, with a tiny fake algorithm and env (no physics): seeding, the run directory,
resume, the resumable-change rule, stops, checkpoints and the metrics rows (rsl_rl's runner tests in spirit)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import pytest
import torch

from bidexhd.algorithms.algorithm import RunSetup
from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.checkpoint import latest_checkpoint
from bidexhd.algorithms.resumable import RESUMABLE_CHANGES
from bidexhd.algorithms.run_dir import resume_run_config
from bidexhd.algorithms.run_log import metric_keys
from bidexhd.algorithms.runner import train
from bidexhd.algorithms.student_config import StudentConfig
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.sim.env_config import EnvConfig
from bidexhd.utils.config_checks import config_from_mapping
from factories import read_metrics_rows


@dataclass(kw_only=True)
class FakeConfig:
    seed: int = 0
    iterations: int = 3
    checkpoint_interval: int = 1
    cpu_budget_minutes: float | None = None
    num_envs: int = 2
    rollouts: int = 4
    device: str = "cpu"
    torch_threads: int | None = None
    learning_rate: float = 0.1

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FakeConfig:
        return config_from_mapping(cls, data)


class FakeEnv:
    """Two worlds whose episodes last 3 steps, each finishing with r1 = r2 = 1 (left) and 0 (right)."""

    num_envs = 2

    def __init__(self) -> None:
        self.steps, self.closed, self.reset_seeds = 0, False, []

    def reset(self, seed: int) -> None:
        self.reset_seeds.append(seed)

    def step(self, actions: torch.Tensor):
        self.steps += 1
        reward = actions.sum(dim=1)
        info = {"reward_terms": {"r_total": {"left": reward, "right": -reward}}, "blowups": 0}
        if self.steps % 3 == 0:
            info["episode"] = {k: torch.tensor([1.0, 0.0]) for k in metric_keys(EnvConfig().thresholds)}
        return actions, {"left": reward}, None, None, info

    def close(self) -> None:
        self.closed = True


class FakeAlgorithm:
    """Acts with global-RNG noise and regresses it: everything it does depends on the seeds and the restored RNGs."""

    kind: ClassVar[str] = "fake"
    columns: ClassVar[tuple[str, ...]] = ("loss",)
    progress: ClassVar[dict[str, str]] = {"loss": "loss"}
    update_first: ClassVar[bool] = False
    calls: ClassVar[list[str]] = []
    on_act: ClassVar[Any] = None

    def __init__(self, config: FakeConfig, setup: RunSetup):
        self.config, self.setup, self.rollouts = config, setup, config.rollouts
        self.env = self.view = FakeEnv()
        self.env_config, self.task_ids = EnvConfig(), ["task_a", "task_b"]
        self.task_digests = {"task_a": "a1", "task_b": "b2"}
        self.net = torch.nn.Linear(3, 3)  # drawn from the seeded RNG
        self.optimizer = torch.optim.SGD(self.net.parameters(), lr=config.learning_rate)
        self.seen: list[torch.Tensor] = []

    @property
    def modules(self) -> dict[str, dict[str, Any]]:
        return {"learner": {"net": self.net, "optimizer": self.optimizer}}

    def run_info(self) -> dict[str, Any]:
        return {"fake_info": 7}

    def checkpoint_fields(self) -> dict[str, Any]:
        return {"fake_field": "x"}

    def start(self, iteration: int) -> None:
        self.calls.append(f"start {iteration}")
        if self.env is not None:
            self.env.reset(seed=self.setup.seed + iteration)

    def act(self, timestep: int) -> torch.Tensor:
        self.calls.append("act")
        if FakeAlgorithm.on_act is not None:
            FakeAlgorithm.on_act(timestep)
        return self.net(torch.randn(2, 3))

    def process_step(self, timestep: int, actions: Any, transition: tuple) -> None:
        self.seen.append(actions)

    def update(self) -> dict[str, float]:
        self.calls.append("update")
        x = torch.randn(8, 3)
        loss = (self.net(x) - x).square().mean()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.seen.clear()
        return {"loss": float(loss.detach())}


@pytest.fixture(autouse=True)
def fresh_calls():
    FakeAlgorithm.calls, FakeAlgorithm.on_act = [], None
    yield
    FakeAlgorithm.on_act = None


def run(config: FakeConfig, run_dir: Path, resume: bool = False, algorithm: type = FakeAlgorithm):
    return train(algorithm, config, run_dir, resume=resume, show_progress=False)


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["modules"]["learner"]["net"]


def test_a_run_writes_config_metrics_and_checkpoints(tmp_path):
    result = run(FakeConfig(iterations=3, checkpoint_interval=2), tmp_path)
    assert not result.interrupted and result.iteration == 3 and result.env_steps == 3 * 2 * 4
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["iter_0000002.pt", "iter_0000003.pt"]
    payload = torch.load(result.checkpoint, weights_only=True)
    assert payload["policy"] == "fake" and payload["fake_field"] == "x" and payload["tasks"] == ["task_a", "task_b"]
    assert payload["iteration"] == 3 and payload["env_steps"] == 24 and payload["cpu_s"] > 0
    assert payload["config"] == FakeConfig(iterations=3, checkpoint_interval=2).to_dict()
    assert payload["stats"]["episodes"] == 2 * (12 // 3)  # an episode per world every 3 steps
    written = json.loads((tmp_path / "config.json").read_text())
    assert written["fake"]["iterations"] == 3 and written["tasks"] == ["task_a", "task_b"]
    assert written["fake_info"] == 7 and written["world_size"] == 1
    assert written["machine"]["versions"]["torch"] == torch.__version__ and written["machine"]["cpu_count"] >= 1
    rows = read_metrics_rows(tmp_path)
    assert [r["iteration"] for r in rows] == ["1", "2", "3"] and [r["env_steps"] for r in rows] == ["8", "16", "24"]
    assert list(rows[0])[-2:] == ["loss", "cpu_s"] and float(rows[-1]["r1@0.1"]) == pytest.approx(0.5)
    assert float(rows[0]["mean_reward"]) == pytest.approx(0.0, abs=1e-6)  # left and right rewards cancel
    assert FakeAlgorithm.calls[:6] == ["start 0", "act", "act", "act", "act", "update"]
    assert result.metrics["r2@0.05"] == pytest.approx(0.5)


def test_the_seed_decides_everything(tmp_path):
    same = [weights(run(FakeConfig(seed=3), tmp_path / name).checkpoint) for name in ("a", "b")]
    other = weights(run(FakeConfig(seed=4), tmp_path / "c").checkpoint)
    assert all(torch.equal(same[0][k], same[1][k]) for k in same[0])
    assert not torch.equal(same[0]["weight"], other["weight"])


def test_a_resumed_run_matches_an_uninterrupted_one(tmp_path):
    straight = run(FakeConfig(iterations=4), tmp_path / "straight")
    run(FakeConfig(iterations=2), tmp_path / "resumed")
    resumed = run(resume_run_config(tmp_path / "resumed", FakeConfig, iterations=4), tmp_path / "resumed", resume=True)
    assert resumed.iteration == 4 and resumed.env_steps == straight.env_steps
    assert FakeAlgorithm.calls.count("start 2") == 1  # the resumed run starts at iteration 2
    a, b = weights(straight.checkpoint), weights(resumed.checkpoint)
    assert all(torch.equal(a[k], b[k]) for k in a)  # RNGs restored after the algorithm drew its initial weights
    assert [r["iteration"] for r in read_metrics_rows(tmp_path / "resumed")] == ["1", "2", "3", "4"]


def test_resume_takes_only_the_resumable_changes_and_refuses_others(tmp_path):
    run(FakeConfig(iterations=1), tmp_path)
    with pytest.raises(ValueError, match="already holds checkpoints"):
        run(FakeConfig(iterations=1), tmp_path)
    with pytest.raises(ValueError, match=r"different configuration \(learning_rate\)"):
        run(FakeConfig(iterations=2, learning_rate=0.5), tmp_path, resume=True)
    changed = resume_run_config(tmp_path, FakeConfig, iterations=5, checkpoint_interval=2, cpu_budget_minutes=9.0,
                                seed=11, learning_rate=None)
    assert (changed.iterations, changed.checkpoint_interval, changed.cpu_budget_minutes) == (5, 2, 9.0)
    assert changed.seed == 0  # not resumable: the checkpoint's
    assert resume_run_config(tmp_path / "empty", FakeConfig) is None

    class OtherKind(FakeAlgorithm):
        kind = "other"

    with pytest.raises(ValueError, match="field 'policy' is 'fake', not 'other'"):
        run(FakeConfig(iterations=2), tmp_path, resume=True, algorithm=OtherKind)


def test_every_kind_of_run_shares_the_one_resumable_rule():
    from bidexhd.cli.train import RESUMED_TEACHER_FLAGS
    from bidexhd.cli.train_student import RESUMED_FLAGS

    assert RESUMED_TEACHER_FLAGS == RESUMED_FLAGS == RESUMABLE_CHANGES
    for config_class in (TeacherConfig, StudentConfig, BCConfig, FakeConfig):
        assert set(RESUMABLE_CHANGES) <= {f.name for f in dataclasses.fields(config_class)}, config_class


def test_sigint_finishes_the_iteration_then_saves(tmp_path):
    FakeAlgorithm.on_act = lambda t: os.kill(os.getpid(), signal.SIGINT) if t == 5 else None  # in iteration 2
    result = run(FakeConfig(iterations=5, checkpoint_interval=0), tmp_path)
    assert result.interrupted and result.iteration == 2 and FakeAlgorithm.calls.count("update") == 2
    assert latest_checkpoint(tmp_path).name == "iter_0000002.pt"
    assert [r["iteration"] for r in read_metrics_rows(tmp_path)] == ["1", "2"]


def test_an_interrupt_inside_a_step_keeps_the_last_finished_iteration(tmp_path):
    def interrupt(timestep: int) -> None:
        if timestep == 6:
            raise KeyboardInterrupt

    FakeAlgorithm.on_act = interrupt
    result = run(FakeConfig(iterations=5, checkpoint_interval=0), tmp_path)
    assert result.interrupted and result.iteration == 1 and result.env_steps == 8
    payload = torch.load(result.checkpoint, weights_only=True)
    assert payload["iteration"] == 1 and payload["env_steps"] == 8


def test_a_cpu_budget_stops_with_a_checkpoint_and_a_resume_may_raise_it(tmp_path):
    spent = run(FakeConfig(iterations=50, checkpoint_interval=0, cpu_budget_minutes=1e-9), tmp_path)
    assert not spent.interrupted and spent.iteration == 1 and spent.checkpoint == latest_checkpoint(tmp_path)
    cpu_s = torch.load(spent.checkpoint, weights_only=True)["cpu_s"]
    raised = run(resume_run_config(tmp_path, FakeConfig, iterations=3, cpu_budget_minutes=1e3), tmp_path, resume=True)
    assert raised.iteration == 3 and torch.load(raised.checkpoint, weights_only=True)["cpu_s"] > cpu_s


def test_update_first_learns_before_the_steps_and_a_run_without_steps_still_logs(tmp_path):
    class LearnsFirst(FakeAlgorithm):
        update_first = True

    run(FakeConfig(iterations=1), tmp_path / "first", algorithm=LearnsFirst)
    assert FakeAlgorithm.calls == ["start 0", "update", "act", "act", "act", "act"]

    class NoSteps(FakeAlgorithm):
        def __init__(self, config, setup):
            super().__init__(config, setup)
            self.env, self.view, self.rollouts = None, None, 0

    result = run(FakeConfig(iterations=2), tmp_path / "none", algorithm=NoSteps)
    assert result.iteration == 2 and result.env_steps == 0
    rows = read_metrics_rows(tmp_path / "none")
    assert [r["episodes"] for r in rows] == ["0", "0"] and rows[0]["r1@0.1"] == "" and rows[0]["loss"]


def test_the_env_is_closed_however_the_run_ends(tmp_path):
    envs: list[FakeEnv] = []

    class Watched(FakeAlgorithm):
        def __init__(self, config, setup):
            super().__init__(config, setup)
            envs.append(self.env)

    def fail(timestep: int) -> None:
        raise RuntimeError("a step failed")

    FakeAlgorithm.on_act = fail
    with pytest.raises(RuntimeError, match="a step failed"):
        run(FakeConfig(), tmp_path, algorithm=Watched)
    assert envs[0].closed
