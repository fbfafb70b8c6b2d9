"""The BC baseline: actions that command given joint targets, dataset collection by physical replay, training and
evaluation with the students' conventions."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from bidexhd.algorithms.bc_config import BCConfig
from bidexhd.algorithms.bc_dataset import BCDataset, actions_for_targets, collect_bc_dataset
from bidexhd.algorithms.policy_kinds import evaluate_checkpoint
from bidexhd.algorithms.train_bc import DATASET, train_bc
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.observation_layout import PROPRIO_SIZE
from bidexhd.sim.retarget import RetargetConfig
from bidexhd.tasks.taskset import TaskSet
from test_train_teacher import tiny_taskset_file

FAST_IK = RetargetConfig(first_iterations=30, iterations=2, max_reseeds=0)


def bc_config(**changes) -> BCConfig:
    base = dict(category="pour", taskset=str(tiny_taskset_file()), k_future=1, num_points=16, hidden_sizes=(32,),
                settle_steps=2, retarget=FAST_IK, env_overrides={"episode_length": 30, "approach_steps": None},
                num_envs=2, rollouts=4,
                nthread=1, iterations=2, batch_size=32, checkpoint_interval=1)
    return BCConfig(**{**base, **changes})


@functools.cache
def tiny_dataset() -> BCDataset:
    taskset = TaskSet.load(tiny_taskset_file())
    config = bc_config()
    return collect_bc_dataset(taskset, taskset.select(split="train"), config.env_config(), k_future=1,
                              num_points=16, settle_steps=2, retarget=FAST_IK, nthread=1, show_progress=False)


@pytest.mark.parametrize("mode", ["absolute", "delta"])
def test_actions_for_targets_inverts_the_env_action_mapping(mode):
    env = BimanualEnv(TaskSet.load(tiny_taskset_file()), 2, nthread=1, config=EnvConfig(action_mode=mode))
    try:
        env.reset(seed=0)
        generator = torch.Generator().manual_seed(0)
        wanted = env.targets + 0.01 * torch.randn(env.targets.shape, generator=generator)  # reachable in one step
        _, reached, _ = env.controls(actions_for_targets(env, wanted))
        assert torch.allclose(reached, wanted, atol=1e-5)
        far = env.targets + 100.0  # beyond every joint limit: the actions saturate instead of overflowing
        assert all(a.abs().max() <= 1.0 for a in actions_for_targets(env, far).values())
    finally:
        env.close()


@pytest.mark.slow
def test_bc_dataset_collects_consistent_observation_action_pairs(tmp_path):
    dataset = tiny_dataset()
    taskset = TaskSet.load(tiny_taskset_file())
    train = taskset.select(split="train")
    assert dataset.task_ids == [t.task_id for t in train]
    assert dataset.observations.shape[1:] == (2, PROPRIO_SIZE + 3 + 3 * 16) and dataset.actions.shape[1:] == (2, 22)
    assert len(dataset.actions) == len(dataset.observations) == len(dataset.task_index) > 2 * len(train)
    assert dataset.actions.abs().max() <= 1.0 and torch.isfinite(dataset.observations).all()
    # each recorded step's previous-action block is the action recorded one step earlier (same task)
    same_task = dataset.task_index[1:] == dataset.task_index[:-1]
    previous = dataset.observations[1:, :, PROPRIO_SIZE - 22 : PROPRIO_SIZE]
    assert torch.allclose(previous[same_task], dataset.actions[:-1][same_task], atol=1e-6)
    assert not torch.allclose(dataset.actions[:, 0], dataset.actions[:1, 0].expand_as(dataset.actions[:, 0]))
    loaded = BCDataset.load(dataset.save(tmp_path / "d.npz"))
    assert torch.equal(loaded.observations, dataset.observations) and loaded.task_ids == dataset.task_ids
    assert set(loaded.replay_metrics) == {f"{m}@{e}" for e in ("0.05", "0.075", "0.1") for m in ("r1", "r2")}
    assert all(len(v) == len(train) and all(0.0 <= x <= 1.0 for x in v) for v in loaded.replay_metrics.values())
    with pytest.raises(ValueError, match="not a BC dataset"):
        np.savez(tmp_path / "other.npz", x=np.zeros(2))
        BCDataset.load(tmp_path / "other.npz")


@pytest.mark.slow
def test_train_bc_writes_the_run_layout_and_evaluates_as_bc(tmp_path):
    tiny_dataset().save(tmp_path / DATASET)  # a run finds its dataset in the run directory (as on resume)
    result = train_bc(bc_config(), tmp_path, show_progress=False)
    assert result.iteration == 2 and result.env_steps == 2 * 2 * 4
    payload = torch.load(result.checkpoint, weights_only=True)
    assert payload["policy"] == "bc" and payload["groups"] == [("pour", "vessel", "vessel")]
    first = torch.load(tmp_path / "checkpoints" / "iter_0000001.pt", weights_only=True)["modules"]["right"]["policy"]
    assert not torch.equal(first["mean.weight"], payload["modules"]["right"]["policy"]["mean.weight"])
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"r1@0.1", "r2@0.1", "train_loss", "fps"} <= set(header)
    evaluation = evaluate_checkpoint(tmp_path, episodes=1, nthread=1)
    assert evaluation["policy"] == "bc" and evaluation["algo"] == "bc" and evaluation["category"] == "pour"
    assert evaluation["splits"]["train"]["num_tasks"] == 2


def test_bc_refuses_torchrun(monkeypatch, capsys):
    from bidexhd.cli.main import main

    monkeypatch.setenv("WORLD_SIZE", "2")
    assert main(["train", "bc", "--category", "lift", "--taskset", "missing.npz"]) == 2
    assert "without torchrun" in capsys.readouterr().err
