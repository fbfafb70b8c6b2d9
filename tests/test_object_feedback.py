"""The object feedback on the wrists (sim/object_feedback.py): its arithmetic, and the env adding it to the residual."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bidexhd.errors import ArgumentError
from bidexhd.report.rows import BASELINE_ROWS
from bidexhd.report.runs import Evaluation
from bidexhd.sim.env_config import EnvConfig, action_label
from bidexhd.sim.object_feedback import ObjectFeedback, ObjectFeedbackConfig
from factories import assert_fused_matches_torch, fused_and_torch, knife_env


def turned_axes() -> torch.Tensor:
    """Left slides along the world axes; right slides turned 90° about z (x → y, y → −x)."""
    turn = torch.tensor([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return torch.stack([torch.eye(3), turn])


def test_the_feedback_is_a_clipped_pi_correction_on_each_sides_slide_axes():
    config = ObjectFeedbackConfig(gain=0.5, integral=0.2, limit=0.04, lift=0.02)
    feedback = ObjectFeedback(config, num_envs=2, axes=turned_axes(), slide_scale=0.04, device=torch.device("cpu"))
    start = torch.zeros(4, 3)
    reference = torch.tensor([[0.0, 0.0, 0.1]] * 4)
    track = torch.tensor([[0.01, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    pos = torch.tensor([[0.0, 0.0, 0.0],    # left env 0, stage 2: 1 cm behind its tracked frame along x
                        [0.0, 0.0, 0.01],   # left env 1, stage 1, not yet carried: no feedback
                        [0.0, 0.0, 0.2],    # right env 0, stage 1, carried 10 cm past x̂_0
                        [0.0, 0.0, 0.1]])   # right env 1, stage 1, carried, at x̂_0
    stage2 = torch.tensor([True, False, False, False])
    feedback.update(pos, start, reference, track, stage2)
    torch.testing.assert_close(feedback.integral, torch.tensor([[0.002, 0, 0], [0, 0, 0], [0, 0, -0.02], [0, 0, 0]]))
    left, right = feedback.actions
    torch.testing.assert_close(left, torch.tensor([[0.007 / 0.04, 0, 0], [0, 0, 0]]))  # 0.5 · 1 cm + 0.2 · 1 cm
    torch.testing.assert_close(right, torch.tensor([[0, 0, -1.0], [0, 0, 0]]))  # −5 cm − 2 cm, clipped at 4 cm
    for _ in range(20):
        feedback.update(pos, start, reference, track, stage2)
    assert float(feedback.integral[0, 0]) == pytest.approx(0.04)  # 21 × 2 mm, stopped at the limit
    assert float(feedback.integral[2, 2]) == pytest.approx(-0.04)
    torch.testing.assert_close(feedback.actions[0, 0], torch.tensor([1.0, 0, 0]))  # the sum is clipped too
    # the right wrist is turned: its first slide points along world y, so a world error along y moves it
    pos[3] = torch.tensor([0.0, -0.01, 0.1])
    feedback.reset(torch.tensor([0, 1]))
    feedback.update(pos, start, reference, track, stage2)
    torch.testing.assert_close(feedback.actions[1, 1], torch.tensor([0.007 / 0.04, 0, 0]))
    gated = ObjectFeedback(ObjectFeedbackConfig(gain=0.5, max_error=0.05), num_envs=2, axes=turned_axes(),
                           slide_scale=0.04, device=torch.device("cpu"))
    gated.update(pos, start, reference, track, stage2)  # right env 0 is 10 cm off: it has left the grasp
    torch.testing.assert_close(gated.actions[:, 0], torch.tensor([[0.005 / 0.04, 0, 0], [0, 0, 0]]))
    policy = np.zeros((2, 22), np.float32)
    assert feedback.add_to("right", policy)[1, :3] == pytest.approx([0.175, 0, 0]) and not policy.any()


def test_the_env_adds_the_feedback_to_the_residual_on_both_step_paths():
    config = {"action_mode": "residual", "object_feedback": ObjectFeedbackConfig(gain=0.5, integral=0.2)}
    env = knife_env(2, **config)
    try:
        env.reset(seed=0)
        zero = {s: torch.zeros(2, 22) for s in ("left", "right")}
        moved = 0
        for _ in range(60):  # the knife tasks start within ε of x̂_0: stage 2 begins after u steps
            feedback = env._feedback
            slides = {s: torch.zeros(2, 22) for s in ("left", "right")}
            for i, s in enumerate(("left", "right")):
                slides[s][:, :3] = feedback.actions[i]
            with_feedback = env.controls(zero)[1]
            env._feedback = None
            by_hand = env.controls(slides)[1]
            env._feedback = feedback
            torch.testing.assert_close(with_feedback, by_hand)
            moved += int(feedback.actions.abs().sum() > 0)
            env.step(zero)
        assert moved > 10
    finally:
        env.close()
    with fused_and_torch(lambda **changes: knife_env(2, **changes), **config) as envs:
        assert_fused_matches_torch(envs, steps=40, seed=3, generator_seed=1)


def test_the_feedback_needs_the_residual_mode_and_is_named_in_the_action_label():
    with pytest.raises(ArgumentError, match=r"object_feedback.*residual"):
        knife_env(1, object_feedback=ObjectFeedbackConfig(integral=0.2))
    with pytest.raises(ArgumentError, match="limit"):
        knife_env(1, action_mode="residual", object_feedback=ObjectFeedbackConfig(integral=0.2, limit=0.1))
    with pytest.raises(ArgumentError, match="integral"):
        ObjectFeedbackConfig(integral=-1.0)
    config = EnvConfig(action_mode="residual", object_feedback=ObjectFeedbackConfig(integral=0.2))
    config.reference.grasp_search.enabled = True
    assert action_label(config) == "residual+grasps+feedback"
    def replay(mode: str) -> Evaluation:
        return Evaluation(path=Path("replay.json"), policy="baseline", algo="replay", ablation="none",
                          teacher_algo=None, k_future=None, category=None, groups=(), thresholds=(0.1,),
                          iteration=0, env_steps=0, episodes_per_task=1, splits={}, action_mode=mode)

    rows = {mode: [spec.name for spec in BASELINE_ROWS if spec.matches(replay(mode))]
            for mode in ("residual", "residual+grasps", "residual+grasps+feedback")}
    assert rows == {"residual": ["replay baseline (zero residual)"],
                    "residual+grasps": ["replay baseline, searched grasps"],
                    "residual+grasps+feedback": ["replay baseline, searched grasps, object feedback"]}
