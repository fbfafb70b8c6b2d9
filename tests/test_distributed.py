"""Data-parallel training: two gloo ranks on CPU average their gradients and end with the same weights; rank 0
alone writes the run. Plus the rank arithmetic (seeds, task shares, threads, pooled statistics) in-process."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bidexhd.algorithms.checkpoint import latest_checkpoint
from bidexhd.algorithms.distributed import DistributedContext, init_distributed
from bidexhd.algorithms.skrl_distributed import moment_sums, moments_from_sums
from test_dagger import student_config
from test_train_teacher import tiny_config

WORKER = Path(__file__).with_name("distributed_worker.py")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def on_two_ranks(out: Path, *args: str) -> list[dict]:
    """distributed_worker.py with `args` on two gloo ranks under torchrun; what each rank saved in `out`."""
    out.mkdir()
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
               "--master-port", str(free_port()), str(WORKER), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return [torch.load(out / f"rank{r}.pt", weights_only=True) for r in (0, 1)]


def train_on_two_ranks(kind: str, config, tmp_path: Path) -> tuple[list[dict], Path]:
    (tmp_path / "config.json").write_text(config.to_json())
    run_dir, out = tmp_path / "run", tmp_path / "out"
    ranks = on_two_ranks(out, kind, str(tmp_path / "config.json"), str(run_dir), str(out))
    assert [r["world_size"] for r in ranks] == [2, 2]
    return ranks, run_dir


@pytest.mark.slow
def test_collectives_pool_over_two_gloo_ranks(tmp_path):
    ranks = on_two_ranks(tmp_path / "out", "collectives", str(tmp_path / "out"))
    for r in ranks:  # the same answers on both ranks
        assert r["summed"] == {"a": 3.0, "terms": {"left": 2.0}} and r["averaged"] == {"a": 1.5}
        assert r["gathered"] == ["episode of rank 0", "episode of rank 1"] and r["any"] == [True, False]
        assert torch.equal(r["rows"], torch.tensor([[0] * 3] * 2 + [[1] * 3] * 2))
        assert torch.equal(r["weight"], torch.zeros(2, 3))  # rank 0's weights
        assert torch.equal(r["grad"], torch.full((2, 3), 0.5))  # the mean of 0 and 1
        assert "disagree on the iteration to start from (0 to 1)" in r["disagreement"]


def assert_gradients_averaged(ranks: list[dict], reductions: int, steps: int) -> None:
    """(b) every all-reduce returned the mean of the ranks' local gradients (which differ: the ranks saw
    different data), and every optimiser step applied exactly what it returned."""
    first, second = (r["reductions"] for r in ranks)
    assert len(first) == len(second) == reductions
    for a, b in zip(first, second, strict=True):
        for local_a, local_b, reduced_a, reduced_b in zip(a["local"], b["local"], a["reduced"], b["reduced"],
                                                          strict=True):
            assert torch.equal(reduced_a, reduced_b)
            torch.testing.assert_close(reduced_a, (local_a + local_b) / 2, rtol=1e-5, atol=1e-7)
    assert any(not torch.allclose(x, y) for a, b in zip(first, second, strict=True)
               for x, y in zip(a["local"], b["local"], strict=True))
    for r in ranks:
        assert len(r["applied"]) == steps and all(r["applied"])


def assert_same_modules(ranks: list[dict], run_dir: Path, names: dict[str, tuple[str, ...]]) -> None:
    """(a) identical weights, buffers and optimiser moments on both ranks, as rank 0's last checkpoint holds them."""
    saved = torch.load(latest_checkpoint(run_dir), weights_only=True)["modules"]
    for uid, modules in names.items():
        for name in modules:
            state = ranks[0]["modules"][uid][name]
            if name == "optimizer":
                moments = [r["modules"][uid][name]["state"] for r in ranks]
                assert moments[0] and all(torch.equal(v, moments[1][i][k]) for i, m in moments[0].items()
                                          for k, v in m.items())
                continue
            for key, value in state.items():
                assert torch.equal(value, ranks[1]["modules"][uid][name][key]), (uid, name, key)
                assert torch.equal(value, saved[uid][name][key]), (uid, name, key)


def assert_rank_zero_wrote_the_run(ranks: list[dict], run_dir: Path) -> None:
    """(c) rank 0 alone wrote checkpoints and metrics; the metrics count both ranks' steps and episodes (12-step
    episodes in 16 steps: each of the 2 × 2 envs has finished one by the end)."""
    assert ranks[0]["saves"] == ["iter_0000001.pt", "iter_0000002.pt"] and ranks[1]["saves"] == []
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["iter_0000001.pt", "iter_0000002.pt"]
    with (run_dir / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["iteration"], r["env_steps"], r["episodes"]) for r in rows] == [("1", "32", "0"), ("2", "64", "4")]
    assert json.loads((run_dir / "config.json").read_text())["world_size"] == 2


@pytest.mark.slow
def test_two_gloo_ranks_train_one_teacher(tmp_path):
    # no gradient clip: the step must apply the all-reduced gradient itself, not a rescaled one
    ranks, run_dir = train_on_two_ranks("teacher", tiny_config(algo="ippo", grad_norm_clip=0.0), tmp_path)
    # reductions: 2 iterations × 2 epochs × 2 mini-batches × 2 hands × (policy, value); a step per hand
    assert_gradients_averaged(ranks, reductions=2 * 2 * 2 * 2 * 2, steps=2 * 2 * 2 * 2)
    assert_same_modules(ranks, run_dir, {uid: ("policy", "value", "observation_preprocessor", "optimizer")
                                         for uid in ("left", "right")})
    for uid in ("left", "right"):  # the scaler saw both ranks' batches: 1 + 2 updates × 2 mini-batches × 2 × 8
        assert ranks[0]["modules"][uid]["observation_preprocessor"]["current_count"] == 1 + 2 * 2 * 2 * 8
    assert_rank_zero_wrote_the_run(ranks, run_dir)


@pytest.mark.slow
def test_two_gloo_ranks_train_one_student(tmp_path):
    # a clip that never binds, for the same reason (the student loop always clips)
    config = student_config(grad_norm_clip=1e9, learning_epochs=2, mini_batches=2, rollouts=8)
    ranks, run_dir = train_on_two_ranks("student", config, tmp_path)
    # one reduction and one step per mini-batch: 2 iterations × 2 epochs × 2 mini-batches
    assert_gradients_averaged(ranks, reductions=2 * 2 * 2, steps=2 * 2 * 2)
    assert_same_modules(ranks, run_dir, {"left": ("policy",), "right": ("policy",), "learner": ("optimizer",)})
    for side in ("left", "right"):  # the normaliser saw both ranks' steps: 2 iterations × 8 steps × 2 envs × 2
        assert ranks[0]["modules"][side]["policy"]["norm.count"] == 2 * 8 * 2 * 2
    assert_rank_zero_wrote_the_run(ranks, run_dir)


def test_rank_seeds_differ_and_rank_zero_keeps_the_run_seed():
    ranks = [DistributedContext(rank=r, world_size=3) for r in range(3)]
    seeds = [rank.seed(7) for rank in ranks]
    assert seeds[0] == 7 and len(set(seeds)) == 3
    assert seeds == [rank.seed(7) for rank in ranks] and ranks[1].seed(8) != seeds[1]


def test_ranks_share_the_tasks_as_one_process_with_all_their_envs_would():
    tasks, num_envs, world = list("abcde"), 2, 3
    per_rank = [DistributedContext(rank=r, world_size=world).rank_tasks(tasks, num_envs) for r in range(world)]
    # env i of a rank runs its list's task i mod M, like BimanualEnv
    covered = [rank_tasks[i % len(tasks)] for rank_tasks in per_rank for i in range(num_envs)]
    assert covered == [tasks[i % len(tasks)] for i in range(world * num_envs)]
    assert all(sorted(t) == tasks for t in per_rank)


def test_rollout_threads_split_the_node_only_when_unset():
    cores = os.cpu_count() or 1
    assert DistributedContext(world_size=4, local_world_size=2).rollout_threads(None) == max(1, cores // 2)
    assert DistributedContext(world_size=4, local_world_size=2).rollout_threads(3) == 3
    assert DistributedContext().rollout_threads(None) is None


def test_pooled_moments_equal_those_of_the_batches_put_together():
    generator = torch.Generator().manual_seed(0)
    batches = [torch.randn(n, 5, generator=generator) * 3 + 1 for n in (7, 12)]
    mean, var, count = moments_from_sums(sum(moment_sums(b) for b in batches))
    together = torch.cat(batches).double()
    assert count == 19
    torch.testing.assert_close(mean, together.mean(0))
    torch.testing.assert_close(var, together.var(0))


def test_a_single_process_run_is_rank_zero_of_one_and_its_collectives_are_identities(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    rank = init_distributed("cpu")
    assert (rank.rank, rank.world_size, rank.device, rank.is_main, rank.distributed) == (0, 1, "cpu", True, False)
    values = {"fps": 10.0, "terms": {"left": 1.0}}
    assert rank.summed(values) == rank.averaged(values) == values
    assert rank.gathered([1, 2]) == [1, 2] and rank.any_rank(True) and not rank.any_rank(False)


def test_a_cuda_run_needs_a_gpu_per_local_rank(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("LOCAL_RANK", str(torch.cuda.device_count()))  # one past the last visible GPU
    with pytest.raises(RuntimeError, match="needs GPU"):
        init_distributed("cuda")
    assert not torch.distributed.is_initialized()
