"""The CPU env's compiled post-physics step (sim/fused_step.py) against its torch definition, step by step."""

from __future__ import annotations

import dataclasses
import functools

import pytest
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.tasks.taskset import TaskSet
from factories import benchmark_taskset_file


@functools.cache
def taskset() -> TaskSet:
    """Three knife pairs: their objects start within 0.1 m of the reference, so stage 2 comes early."""
    return TaskSet.load(benchmark_taskset_file(("lift", "utensil", "shape"), 3, min_group_size_for_test=99))


def loose_config(**reward_changes) -> EnvConfig:
    """Wide thresholds and short episodes, so stage switches, tracking hits and resets all happen in 150 steps."""
    config = EnvConfig(episode_length=45, u=3, thresholds=(0.05, 0.3, 0.6), seed=4)
    config.reward = dataclasses.replace(config.reward, eps_succ=0.45, **reward_changes)
    return config


def assert_same_rollout(config: EnvConfig, num_envs: int = 5, steps: int = 150) -> dict[str, int]:
    """Step a fused and a torch env with the same actions; return counts of what the rollout went through."""
    envs = [BimanualEnv(taskset(), num_envs, nthread=1, config=dataclasses.replace(config, fused_cpu_step=fused),
                        tasks=taskset().tasks) for fused in (True, False)]
    assert envs[0]._fused is not None and envs[1]._fused is None
    first = [env.reset(seed=2)[0] for env in envs]
    for side in ("left", "right"):
        torch.testing.assert_close(first[0][side], first[1][side], atol=2e-5, rtol=1e-5)
    generator = torch.Generator().manual_seed(0)
    seen = {"stage2": 0, "episodes": 0, "hits": 0, "lifts": 0}
    for step in range(steps):
        actions = {s: torch.rand(num_envs, 22, generator=generator) * 2 - 1 for s in ("left", "right")}
        fused, reference = (env.step(actions) for env in envs)
        for side in ("left", "right"):
            for out in range(3):  # observations, rewards, terminated
                torch.testing.assert_close(fused[out][side], reference[out][side], atol=2e-4, rtol=1e-4,
                                           msg=lambda m, s=side, o=out, t=step: f"step {t} {s} output {o}: {m}")
            assert torch.equal(fused[3][side], reference[3][side])
            for term, values in reference[4]["reward_terms"].items():
                torch.testing.assert_close(fused[4]["reward_terms"][term][side], values[side], atol=2e-4, rtol=1e-4)
        assert fused[4].keys() == reference[4].keys()
        if "episode" in reference[4]:
            for key, value in reference[4]["episode"].items():
                torch.testing.assert_close(fused[4]["episode"][key], value)
            seen["episodes"] += len(value)
        a, b = envs[0].stages, envs[1].stages
        for name in ("consecutive", "step", "reach_step", "stage2"):
            assert torch.equal(getattr(a, name), getattr(b, name)), (step, name)
        for name in ("run", "r1", "hits", "pending", "index"):
            assert torch.equal(getattr(envs[0].metrics, name), getattr(envs[1].metrics, name)), (step, name)
        quantities = [env.quantities() for env in envs]
        for key, value in quantities[1].items():
            torch.testing.assert_close(quantities[0][key], value, atol=2e-5, rtol=1e-5)
        seen["stage2"] += int(b.stage2.sum())
        seen["hits"] += int(envs[1].metrics.hits.sum())
        seen["lifts"] += int((reference[4]["reward_terms"]["r_lift"]["left"] != 0).sum())
    for env in envs:
        env.close()
    return seen


def test_the_fused_step_matches_the_torch_step_through_stages_metrics_and_resets():
    seen = assert_same_rollout(loose_config())
    # the comparison covered the paths that matter, not just stage 1
    assert seen["stage2"] > 50 and seen["episodes"] >= 10 and seen["hits"] > 0


@pytest.mark.parametrize("changes", [
    {"use_stage1": False, "free_steps": 7}, {"use_grasp_centre": False}, {"use_bonus": False},
    {"gate": "or", "lambda_w": 0.3}, {"quat_distance": "cosine", "align_in_stage2": False}])
def test_the_fused_step_follows_every_reward_switch(changes):
    assert_same_rollout(loose_config(**changes), num_envs=3, steps=60)


def test_the_fused_step_without_targets_in_the_observation():
    config = dataclasses.replace(loose_config(), include_targets=False)
    assert_same_rollout(config, num_envs=2, steps=30)
