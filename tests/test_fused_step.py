"""The CPU env's compiled post-physics step (sim/fused_step.py) against its torch definition, step by step."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
import torch

from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.reward import TERM_KEYS, RewardScales
from bidexhd.tasks.taskset import TaskSet
from factories import knife_taskset_file


@functools.cache
def taskset() -> TaskSet:
    """Three knife pairs: their objects start within 0.1 m of the reference, so stage 2 comes early."""
    return TaskSet.load(knife_taskset_file(3))


def loose_config(**reward_changes) -> EnvConfig:
    """Wide thresholds and short episodes, so stage switches, tracking hits and resets all happen in 150 steps;
    the metric thresholds include ε_succ, one stricter and one looser (their own stage clocks)."""
    config = EnvConfig(episode_length=45, u=3, thresholds=(0.05, 0.1, 0.3, 0.45, 0.6), seed=4)
    config.reward = dataclasses.replace(config.reward, eps_succ=0.45, **reward_changes)
    return config


def assert_same_rollout(config: EnvConfig, num_envs: int = 5, steps: int = 150, fused_threads: int = 1
                        ) -> dict[str, int]:
    """Step a fused and a torch env with the same actions; return counts of what the rollout went through. The
    fused env steps its physics in `fused_threads` threads, the torch env in one."""
    envs = [BimanualEnv(taskset(), num_envs, nthread=threads, tasks=taskset().tasks,
                        config=dataclasses.replace(config, fused_cpu_step=fused))
            for fused, threads in ((True, fused_threads), (False, 1))]
    assert envs[0]._fused is not None and envs[1]._fused is None
    assert envs[0].physics.nthread == fused_threads
    first = [env.reset(seed=2)[0] for env in envs]
    for side in ("left", "right"):
        torch.testing.assert_close(first[0][side], first[1][side], atol=2e-5, rtol=1e-5)
    generator = torch.Generator().manual_seed(0)
    seen = {"stage2": 0, "episodes": 0, "hits": 0, "lifts": 0, "own_clocks": 0}
    kept: list[tuple[torch.Tensor, torch.Tensor]] = []  # the fused env's last step's tensors and their copies
    succ = config.thresholds.index(config.reward.eps_succ)
    for step in range(steps):
        actions = {s: torch.rand(num_envs, 22, generator=generator) * 2 - 1 for s in ("left", "right")}
        pull_objects(envs, [1, 2][: num_envs - 1])
        fused, reference = (env.step(actions) for env in envs)
        for tensor, copy in kept:  # the fused env reuses its buffers, but not the previous step's (skrl stores them)
            assert torch.equal(tensor, copy), step
        kept = [(t, t.clone()) for t in step_tensors(fused)]
        for side in ("left", "right"):
            for out in range(3):  # observations, rewards, terminated
                torch.testing.assert_close(fused[out][side], reference[out][side], atol=2e-4, rtol=1e-4,
                                           msg=lambda m, s=side, o=out, t=step: f"step {t} {s} output {o}: {m}")
            assert torch.equal(fused[3][side], reference[3][side])
            for term, values in reference[4]["reward_terms"].items():
                torch.testing.assert_close(fused[4]["reward_terms"][term][side], values[side], atol=2e-4, rtol=1e-4)
        assert fused[4].keys() == reference[4].keys()
        assert tuple(fused[4]["reward_terms"]) == tuple(reference[4]["reward_terms"]) == TERM_KEYS
        if "episode" in reference[4]:
            for key, value in reference[4]["episode"].items():
                torch.testing.assert_close(fused[4]["episode"][key], value)
            seen["episodes"] += len(value)
        a, b = envs[0].stages, envs[1].stages
        for name in ("consecutive", "step", "reach_step", "stage2"):
            assert torch.equal(getattr(a, name), getattr(b, name)), (step, name)
        for name in ("run", "r1", "elapsed", "hits", "pending", "index"):
            assert torch.equal(getattr(envs[0].metrics, name), getattr(envs[1].metrics, name)), (step, name)
        if config.reward.use_stage1:
            for env in envs:  # the ε_succ threshold's clock is the env's own
                assert_clock_is_the_env_clock(env, succ, step)
        clocks = envs[1].metrics.elapsed
        seen["own_clocks"] += int(((clocks >= 0) & (clocks != clocks[succ])).any(0).sum())
        quantities = [env.quantities() for env in envs]
        for key, value in quantities[1].items():
            torch.testing.assert_close(quantities[0][key], value, atol=2e-5, rtol=1e-5)
        seen["stage2"] += int(b.stage2.sum())
        seen["hits"] += int(envs[1].metrics.hits.sum())
        seen["lifts"] += int((reference[4]["reward_terms"]["r_lift"]["left"] != 0).sum())
    for env in envs:
        env.close()
    return seen


def step_tensors(out: tuple) -> list[torch.Tensor]:
    """Every tensor of one `BimanualEnv.step` result: observations, rewards, flags and reward terms."""
    observations, rewards, terminated, truncated, info = out
    tensors = [d[side] for d in (observations, rewards, terminated, truncated) for side in ("left", "right")]
    return tensors + [by_side[side] for by_side in info["reward_terms"].values() for side in ("left", "right")]


def pull_objects(envs: list[BimanualEnv], pulled: list[int], rate: float = 0.12) -> None:
    """Move the objects of envs `pulled` a share of the way to x̂_0 and stop them, the same in every env: random
    actions barely move them, and the metrics' stricter thresholds then meet their holds later than ε_succ."""
    n, ids = envs[0].num_envs, np.asarray(pulled)
    shift = rate * (envs[1].task_data.reference_pos - envs[1].quantities()["obj_pos"]).numpy()
    for env in envs:
        for side_index, side in enumerate(("left", "right")):
            index = getattr(env.scene, side)
            env.physics.qpos[ids, index.object_qpos_adr : index.object_qpos_adr + 3] += shift[side_index * n + ids]
            env.physics.qvel[ids, index.object_dof_adr : index.object_dof_adr + 6] = 0.0


def assert_clock_is_the_env_clock(env: BimanualEnv, k: int, step: int) -> None:
    st, me = env.stages, env.metrics
    assert torch.equal(me.r1[k], st.stage2), step
    assert torch.equal(me.elapsed[k], torch.where(st.stage2, st.step - st.reach_step, -1)), step
    index = st.tracking_index(env.task_data.track_length)
    assert torch.equal(torch.where(st.stage2, me.index[k], -1), torch.where(st.stage2, index, -1)), step


def test_the_fused_step_matches_the_torch_step_through_stages_metrics_and_resets():
    """With two physics threads (worlds split over chunks and threads) against the torch step in one."""
    seen = assert_same_rollout(loose_config(), fused_threads=2)
    # the comparison covered the paths that matter, not just stage 1, and thresholds on clocks of their own
    assert seen["stage2"] > 50 and seen["episodes"] >= 10 and seen["hits"] > 0 and seen["own_clocks"] > 20


@pytest.mark.parametrize("changes", [
    {"use_stage1": False, "free_steps": 7}, {"use_grasp_centre": False}, {"use_bonus": False},
    {"gate": "or", "lambda_w": 0.3}, {"quat_distance": "cosine", "align_in_stage2": False},
    {"scales": RewardScales(appro=2.0, lift=0.0, bonus=3.0, track=0.5)},
    {"scales": RewardScales(contact=1.5), "contact_distance": 0.3}, {"align_to_track": True},
    {"scales": RewardScales(action=0.7)}])
def test_the_fused_step_follows_every_reward_switch(changes):
    assert_same_rollout(loose_config(**changes), num_envs=3, steps=60)


def test_the_fused_step_without_targets_in_the_observation():
    config = dataclasses.replace(loose_config(), include_targets=False)
    assert_same_rollout(config, num_envs=2, steps=30)


def test_the_kernels_state_views_share_the_trackers_storage():
    """The fused step advances StageTracker and EpisodeMetrics through their public numpy views, in place: writes
    reach the tensors, and resets keep the storage the views point to."""
    from bidexhd.sim.metrics import EpisodeMetrics
    from bidexhd.sim.stages import StageTracker

    stages, metrics = StageTracker(3), EpisodeMetrics(3, thresholds=(0.05, 0.1))
    views = {**stages.numpy_views(), **{f"m.{k}": v for k, v in metrics.numpy_views().items()}}
    views["step"][1], views["stage2"][2], views["m.hits"][1, 0] = 5, True, 4
    assert stages.step.tolist() == [0, 5, 0] and stages.stage2.tolist() == [False, False, True]
    assert metrics.hits[1].tolist() == [4, 0, 0] and views["m.eps"].tolist() == pytest.approx([0.05, 0.1])
    stages.reset(torch.tensor([1, 2]))
    metrics.finish(torch.tensor([0]))
    assert views["step"].tolist() == [0, 0, 0] and not views["stage2"].any() and views["m.hits"].sum() == 0
