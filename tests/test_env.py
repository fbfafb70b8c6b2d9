"""BimanualEnv on the real default task suite: every task steps, resets, rewards and metrics are wired."""

import numpy as np
import pytest
import torch

from bidexhd.datasets.task_suite import build_demonstrations, load_suite
from bidexhd.sim.env import BimanualEnv
from bidexhd.sim.env_config import EnvConfig
from bidexhd.sim.reward import RewardConfig
from bidexhd.tasks.builder import build_taskset


@pytest.fixture(scope="module")
def taskset(registry):
    demos, _ = build_demonstrations(load_suite(), registry, show_progress=False)
    return build_taskset(demos, "grab_default", registry, show_progress=False)


def random_actions(env, generator):
    return {s: torch.rand(env.num_envs, 22, generator=generator) * 2 - 1 for s in env.agents}


@pytest.mark.slow
def test_every_task_steps_with_zero_and_random_actions(taskset):
    env = BimanualEnv(taskset, len(taskset.tasks), tasks=taskset.tasks, nthread=2)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"left", "right"}
    assert obs["left"].shape == (len(taskset.tasks), env.observation_size)
    zero = {s: torch.zeros(env.num_envs, 22) for s in env.agents}
    generator = torch.Generator().manual_seed(0)
    for step in range(6):
        obs, rewards, terminated, truncated, _ = env.step(zero if step < 3 else random_actions(env, generator))
        for side in env.agents:
            assert torch.isfinite(obs[side]).all() and torch.isfinite(rewards[side]).all()
            assert rewards[side].shape == terminated[side].shape == truncated[side].shape == (env.num_envs, 1)
    env.close()


def test_same_seed_gives_identical_rollouts(taskset):
    def run():
        env = BimanualEnv(taskset, 4, nthread=2)
        env.reset(seed=3)
        generator = torch.Generator().manual_seed(1)
        trace = [env.step(random_actions(env, generator))[0]["right"] for _ in range(10)]
        env.close()
        return torch.stack(trace)

    assert torch.equal(run(), run())


def test_forced_blow_up_resets_only_that_env(taskset):
    env = BimanualEnv(taskset, 4, nthread=2)
    env.reset(seed=0)
    zero = {s: torch.zeros(4, 22) for s in env.agents}
    for _ in range(3):
        env.step(zero)
    before = env.physics.state.copy()
    env.physics.state[2, env.physics.qvel_slice] = np.nan
    _, _, terminated, _, info = env.step(zero)
    assert info["blowups"] == 1 and env.blowups == 1
    assert terminated["left"][:, 0].tolist() == [False, False, True, False]
    assert env.physics.state[2, 0] == 0.0  # env 2 restarted its clock
    assert (env.physics.state[[0, 1, 3], 0] > before[[0, 1, 3], 0]).all()
    assert env.episode_step.tolist() == [4, 4, 0, 4]
    assert "episode" in info and info["episode"]["task_index"].tolist() == [2]
    env.close()


def test_reward_terms_match_the_observed_state(taskset):
    env = BimanualEnv(taskset, 3, nthread=1)
    env.reset(seed=0)
    _, rewards, _, _, info = env.step({s: torch.zeros(3, 22) for s in env.agents})
    q = env.quantities()
    centre, palm, tips = q["centre"], q["palm_pos"], q["fingertips"]
    expected_appro = -(palm - centre).norm(dim=1) - 2.0 * (tips - centre[:, None]).norm(dim=2).sum(1)
    appro = torch.cat([info["reward_terms"]["r_appro"]["left"], info["reward_terms"]["r_appro"]["right"]])
    torch.testing.assert_close(appro, expected_appro)
    # at the start the hands are far away: no lift and no tracking; the bonus follows the object distance
    terms = {k: torch.cat([v["left"], v["right"]]) for k, v in info["reward_terms"].items()}
    assert (terms["r_lift"] == 0).all() and (terms["r_track"] == 0).all()
    distance = (q["obj_pos"] - env.task_data.reference_pos).norm(dim=1)
    torch.testing.assert_close(terms["r_bonus"], torch.where(distance <= 0.1, 1 / (1 + distance), 0.0))
    torch.testing.assert_close(rewards["left"][:, 0], 0.5 * terms["r_appro"][:3] + terms["r_bonus"][:3])
    env.close()


def test_ablation_switches_reach_the_reward(taskset):
    base = BimanualEnv(taskset, 2, nthread=1)
    no_stage1 = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(reward=RewardConfig(use_stage1=False)))
    geometric = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(reward=RewardConfig(use_grasp_centre=False)))
    zero = {s: torch.zeros(2, 22) for s in base.agents}
    results = []
    for env in (base, no_stage1, geometric):
        env.reset(seed=0)
        results.append(env.step(zero))
        env.close()
    assert (results[0][1]["left"] < 0).all()
    assert (results[1][1]["left"] == 0).all()  # no r_align without stage 1, and no tracking yet
    assert not torch.allclose(results[0][1]["left"], results[2][1]["left"])


def test_absolute_and_delta_action_modes(taskset):
    env = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(action_mode="delta", delta_scale=0.1))
    env.reset(seed=0)
    start = env.targets.clone()
    env.step({s: torch.ones(2, 22) for s in env.agents})
    span = env._high - env._low
    torch.testing.assert_close(env.targets, torch.minimum(start + 0.1 * span, env._high))
    absolute = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(hand_smoothing=1.0, wrist_smoothing=1.0))
    absolute.reset(seed=0)
    _, targets, _ = absolute.controls({s: torch.ones(2, 22) for s in env.agents})
    torch.testing.assert_close(targets, absolute._high.expand(2, -1))
    env.close()
    absolute.close()


def test_absolute_targets_follow_a_moving_average(taskset):
    env = BimanualEnv(taskset, 2, nthread=1, config=EnvConfig(hand_smoothing=0.25, wrist_smoothing=0.5))
    env.reset(seed=0)
    start = env.targets.clone()
    _, targets, _ = env.controls({s: torch.ones(2, 22) for s in env.agents})
    expected = torch.tensor(([0.5] * 6 + [0.25] * 16) * 2).expand(2, -1)
    torch.testing.assert_close(targets, start + expected * (env._high - start))
    assert (targets - start).abs().max() > 0.1  # the commanded targets were far from the start pose
    with pytest.raises(ValueError, match="hand_smoothing"):
        EnvConfig(hand_smoothing=0.0)
    env.close()


def test_stage_two_starts_once_both_objects_hold_their_reference(taskset):
    """Teleport both objects to their reference positions and keep them there: stage 2 after u steps."""
    env = BimanualEnv(taskset, 1, nthread=1, config=EnvConfig(u=3, object_noise=0.0))
    env.reset(seed=0)
    reference = env.task_data.reference_pos.numpy()
    zero = {s: torch.zeros(1, 22) for s in env.agents}
    stages = []
    for _ in range(5):
        state_qpos = env.physics.qpos.copy()
        for row, adr in enumerate(env._object_qpos):
            state_qpos[0, adr : adr + 3] = reference[row]
            state_qpos[0, adr + 3 : adr + 7] = env.task_data.reference_quat[row].numpy()
        env.physics.set_state(np.array([0]), state_qpos)
        env.step(zero)
        stages.append(bool(env.stages.stage2[0]))
    assert stages == [False, False, True, True, True]
    env.close()


def test_an_object_out_of_reach_ends_the_episode(taskset):
    env = BimanualEnv(taskset, 2, nthread=1)
    env.reset(seed=0)
    qpos = env.physics.qpos.copy()
    adr = env._object_qpos[1]  # the tool
    qpos[1, adr : adr + 3] = [1.5, 0.5, 0.8]
    env.physics.set_state(np.array([1]), qpos[1:])
    _, _, terminated, _, info = env.step({s: torch.zeros(2, 22) for s in env.agents})
    assert terminated["right"][:, 0].tolist() == [False, True] and info["blowups"] == 0
    env.close()


def test_a_segment_longer_than_the_episode_ends_by_finishing_not_by_time_out():
    """The time-out is raised to hold stage 1, the u-step hold and the whole tracked segment (issue 13.5): the knife
    tasks start within ε of x̂_0, so holding still switches to stage 2 after u steps and the episode ends when the
    tracking clock has played the segment, although episode_length (10) is far shorter."""
    from bidexhd.tasks.taskset import TaskSet
    from factories import suite_taskset_file

    knives = TaskSet.load(suite_taskset_file(("lift", "utensil", "shape"), 2, min_group_size_for_test=99))
    ends = {}
    for approach in (150, None):
        config = EnvConfig(action_mode="delta", object_noise=0.0, episode_length=10, approach_steps=approach)
        env = BimanualEnv(knives, 1, nthread=1, config=config, tasks=knives.tasks[:1])
        task = knives.tasks[0]
        try:
            f = config.tracking_frequency(task.fps)  # 2: the default clock plays GRAB 1.5× slower, rounded up
            assert env.max_episode_length == (max(10, 150 + config.u + (task.track_length - 1) * f
                                                   + config.episode_margin) if approach else 10)
            env.reset(seed=0)
            zero = {s: torch.zeros(1, 22) for s in env.agents}
            for step in range(1, env.max_episode_length + 1):
                _, _, terminated, truncated, _ = env.step(zero)
                if terminated["left"].any() or truncated["left"].any():
                    ends[approach] = (step, bool(terminated["left"][0, 0]))
                    break
        finally:
            env.close()
    assert task.track_length > 10 + 1
    assert ends[None] == (10, False)  # cut by the time-out
    step, finished = ends[150]
    assert finished, ends  # the segment was played to its end, well before the raised time-out
    assert abs(step - (EnvConfig().u + (task.track_length - 1) * f)) <= 1, (step, task.track_length)
