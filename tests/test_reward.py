import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from bidexhd.sim.reward import RewardConfig, RewardScales, side_reward
from bidexhd.sim.vector_math import rotation_angles

DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA"))]
Q90Z = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # 90° about z, w-x-y-z


def t(*rows, dtype=torch.float64):
    return torch.tensor(rows, dtype=dtype)


def scene(**overrides):
    """One env: grasp centre at the origin, wrist 0.1 m away, tips 0.1 + 0.1 + 0.1 + 0 = 0.3 m in total,
    object 0.05 m short of its reference x̂_0 = (0, 0, 0.2) which is 0.2 m from x_0 = 0, rotated 90° from q̂_0,
    0.1 m from the tracking target; in stage 2."""
    inputs = dict(
        wrist_pos=t((0.1, 0, 0)),
        fingertip_pos=t(((0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1), (0, 0, 0))),
        grasp_centre=t((0, 0, 0)),
        object_pos=t((0, 0, 0.15)),
        object_quat=t((1, 0, 0, 0)),
        reference_pos=t((0, 0, 0.2)),
        reference_quat=t(Q90Z),
        initial_pos=t((0, 0, 0)),
        track_target=t((0, 0, 0.25)),
        stage2=torch.tensor([True]),
        action=t((0.5, -1.0, 0.0, 0.0)),
    )
    inputs.update(overrides)
    return inputs


def value(out, key):
    return out[key].item()


def test_every_term_matches_the_hand_computed_values():
    out = side_reward(RewardConfig(), **scene())
    r_appro = -0.1 - 2.0 * 0.3
    r_lift = (1 - 0.05 / 0.2) - 0.1 * (math.pi / 2)  # gate holds: 0.1 <= 0.12 and 0.3 <= 0.48
    r_bonus = 1 / (1 + 0.05)
    r_align = 0.5 * r_appro + 1.0 * r_lift + 1.0 * r_bonus
    r_track = math.exp(-15.0 * 0.1)
    expected = dict(r_appro=r_appro, r_lift=r_lift, r_bonus=r_bonus, r_align=r_align, r_track=r_track,
                    r_action=-(0.25 + 1.0) / 4,
                    r_total=r_align + 1.0 * r_track, d_wrist=0.1, d_tips=0.3, d_ref=0.05, d_init=0.2,
                    d_quat=math.pi / 2, d_track=0.1)
    for key, number in expected.items():
        assert value(out, key) == pytest.approx(number, abs=1e-12), key
    assert out["gate"].item() and out["within_succ"].item()


def test_lift_position_part_is_clipped_at_zero_but_the_quaternion_penalty_stays():
    out = side_reward(RewardConfig(), **scene(object_pos=t((0, 0, -0.1))))  # 0.3 m from x̂_0, farther than x_0
    assert value(out, "r_lift") == pytest.approx(-0.1 * math.pi / 2)
    assert value(out, "r_bonus") == 0.0


def test_weights_enter_linearly():
    config = RewardConfig(w_r=1.0, w_t=10.0, w_q=0.0, scales=RewardScales(appro=2.0, lift=3.0, bonus=4.0, track=5.0))
    out = side_reward(config, **scene())
    r_appro, r_lift, r_bonus, r_track = -0.1 - 1.0 * 0.3, 0.75, 1 / 1.05, math.exp(-10.0 * 0.1)
    assert value(out, "r_appro") == pytest.approx(r_appro)
    assert value(out, "r_lift") == pytest.approx(r_lift)
    assert value(out, "r_total") == pytest.approx(2 * r_appro + 3 * r_lift + 4 * r_bonus + 5 * r_track)


def test_bonus_is_paid_up_to_and_including_eps_succ():
    config = RewardConfig(eps_succ=0.125)  # exactly representable, so the boundary is exact
    at = side_reward(config, **scene(reference_pos=t((0, 0, 0.25)), object_pos=t((0, 0, 0.125))))
    assert value(at, "r_bonus") == pytest.approx(1 / 1.125)
    beyond = side_reward(config, **scene(reference_pos=t((0, 0, 0.25)), object_pos=t((0, 0, 0.125 - 1e-6))))
    assert value(beyond, "r_bonus") == 0.0 and not beyond["within_succ"].item()


def gate_scene(wrist, tip):
    """Wrist `wrist` m from the centre, every one of the four tips `tip` m from it."""
    tips = t(((tip, 0, 0), (0, tip, 0), (0, 0, tip), (-tip, 0, 0)))
    return scene(wrist_pos=t((wrist, 0, 0)), fingertip_pos=tips)


@pytest.mark.parametrize(("wrist", "tip", "and_gate", "or_gate"), [
    (0.125, 0.125, True, True),  # both exactly at the bounds (0.125 and 4 · 0.125 = 0.5): inclusive
    (0.13, 0.125, False, True),
    (0.125, 0.13, False, True),
    (0.13, 0.13, False, False),
])
def test_gate_at_the_thresholds(wrist, tip, and_gate, or_gate):
    lift = 0.75 - 0.1 * math.pi / 2
    for gate, expected in (("and", and_gate), ("or", or_gate)):
        config = RewardConfig(lambda_w=0.125, lambda_ft=0.5, gate=gate)
        out = side_reward(config, **gate_scene(wrist, tip))
        assert out["gate"].item() is expected
        assert value(out, "r_lift") == pytest.approx(lift if expected else 0.0)
        assert value(out, "r_appro") == pytest.approx(-wrist - 2.0 * 4 * tip)  # never gated


def test_default_gate_bounds():
    inside = side_reward(RewardConfig(), **gate_scene(0.12 - 1e-6, 0.12 - 1e-6))
    assert inside["gate"].item()
    wrist_out = side_reward(RewardConfig(), **gate_scene(0.12 + 1e-6, 0.1))
    tips_out = side_reward(RewardConfig(), **gate_scene(0.1, 0.12 + 1e-6))  # sum just above 0.48
    assert not wrist_out["gate"].item() and not tips_out["gate"].item()


def test_tracking_is_paid_in_stage_2_only_and_alignment_in_both_by_default():
    s1 = side_reward(RewardConfig(), **scene(stage2=torch.tensor([False])))
    s2 = side_reward(RewardConfig(), **scene())
    assert value(s1, "r_track") == 0.0
    assert value(s1, "r_total") == pytest.approx(value(s1, "r_align"))
    assert value(s2, "r_align") == pytest.approx(value(s1, "r_align"))  # paper: r_align stays in stage 2
    assert value(s2, "r_total") == pytest.approx(value(s1, "r_align") + math.exp(-1.5))


def test_align_in_stage2_false_drops_alignment_after_the_switch_only():
    inputs = {k: v.repeat(2, *[1] * (v.dim() - 1)) for k, v in scene().items()}
    inputs["stage2"] = torch.tensor([True, False])
    default = side_reward(RewardConfig(), **inputs)
    out = side_reward(RewardConfig(align_in_stage2=False), **inputs)
    for key in ("r_appro", "r_lift", "r_bonus", "r_align"):
        assert out[key][0].item() == 0.0
        assert out[key][1].item() == default[key][1].item()
    torch.testing.assert_close(out["r_track"], default["r_track"])
    assert out["r_total"][0].item() == pytest.approx(math.exp(-1.5))


def test_without_bonus_only_the_bonus_disappears():
    default = side_reward(RewardConfig(), **scene())
    out = side_reward(RewardConfig(use_bonus=False), **scene())
    assert value(out, "r_bonus") == 0.0
    assert value(out, "r_align") == pytest.approx(value(default, "r_align") - 1.0 / 1.05)
    for key in ("r_appro", "r_lift", "r_track", "d_ref", "within_succ", "gate"):
        assert out[key].item() == default[key].item(), key


def test_without_stage1_only_tracking_is_paid():
    inputs = {k: v.repeat(2, *[1] * (v.dim() - 1)) for k, v in scene().items()}
    inputs["stage2"] = torch.tensor([True, False])
    out = side_reward(RewardConfig(use_stage1=False), **inputs)
    for key in ("r_appro", "r_lift", "r_bonus", "r_align"):
        assert out[key].tolist() == [0.0, 0.0], key
    assert out["r_total"].tolist() == pytest.approx([math.exp(-1.5), 0.0])
    assert out["d_wrist"].tolist() == pytest.approx([0.1, 0.1])  # diagnostics are still computed


def test_without_grasp_centre_the_geometric_centre_replaces_it_everywhere():
    centre = t((0.05, 0, 0))
    with pytest.raises(ValueError, match="geometric_centre"):
        side_reward(RewardConfig(use_grasp_centre=False), **scene())
    out = side_reward(RewardConfig(use_grasp_centre=False), **scene(geometric_centre=centre))
    same = side_reward(RewardConfig(), **scene(grasp_centre=centre))
    for key in out:
        assert out[key].item() == same[key].item(), key
    assert value(out, "d_wrist") == pytest.approx(0.05)
    # tips at (0.1,0,0), (0,0.1,0), (0,0,0.1), 0 seen from (0.05,0,0)
    assert value(out, "d_tips") == pytest.approx(0.05 + 2 * math.sqrt(0.05**2 + 0.1**2) + 0.05)
    ignored = side_reward(RewardConfig(), **scene(geometric_centre=centre))
    assert value(ignored, "d_wrist") == pytest.approx(0.1)  # the default uses the grasp centre


def test_quaternion_distance_options():
    cosine = side_reward(RewardConfig(quat_distance="cosine"), **scene())
    assert value(cosine, "d_quat") == pytest.approx(1.0)  # 1 − cos 90°
    assert value(cosine, "r_lift") == pytest.approx(0.75 - 0.1 * 1.0)
    no_rot = side_reward(RewardConfig(w_q=0.0), **scene())
    assert value(no_rot, "r_lift") == pytest.approx(0.75)


def test_quat_angle_known_values():
    identity = t((1, 0, 0, 0))
    assert rotation_angles(identity, t(Q90Z)).item() == pytest.approx(math.pi / 2)
    assert rotation_angles(identity, t((0, 1, 0, 0))).item() == pytest.approx(math.pi)  # 180° about x
    assert rotation_angles(t(Q90Z), -t(Q90Z)).item() == pytest.approx(0.0, abs=1e-12)  # q and −q: same rotation
    assert rotation_angles(identity, 3 * t(Q90Z)).item() == pytest.approx(math.pi / 2)  # scale does not matter
    small = torch.tensor([[math.cos(5e-4), math.sin(5e-4), 0, 0]], dtype=torch.float32)
    assert rotation_angles(torch.tensor([[1.0, 0, 0, 0]]), small).item() == pytest.approx(1e-3, rel=1e-4)


def test_quat_angle_matches_scipy_on_random_rotations():
    r1, r2 = Rotation.random(64, random_state=0), Rotation.random(64, random_state=1)
    wxyz = lambda r: torch.from_numpy(np.roll(r.as_quat(), 1, axis=-1))  # noqa: E731
    expected = (r1.inv() * r2).magnitude()
    np.testing.assert_allclose(rotation_angles(wxyz(r1), wxyz(r2)).numpy(), expected, atol=1e-10)


def test_no_nan_when_the_object_starts_at_its_reference():
    start = t((0, 0, 0.2))
    for offset, r_pos in ((0.0, 1.0), (0.005, 0.5), (0.02, 0.0)):  # ramp over min_lift_distance = 0.01
        out = side_reward(RewardConfig(w_q=0.0), **scene(initial_pos=start, object_pos=t((0, 0, 0.2 - offset)),
                                                        object_quat=t(Q90Z)))
        assert all(torch.isfinite(v.double()).all() for v in out.values())
        assert value(out, "r_lift") == pytest.approx(r_pos)


@pytest.mark.parametrize("device", DEVICES)
def test_batched_shapes_devices_and_independence(device):
    n = 7
    g = torch.Generator().manual_seed(0)
    rand = lambda *shape, scale=0.2: (scale * torch.randn(*shape, generator=g)).to(device)  # noqa: E731
    inputs = dict(wrist_pos=rand(n, 3), fingertip_pos=rand(n, 4, 3), grasp_centre=rand(n, 3, scale=0.05),
                  object_pos=rand(n, 3, scale=0.1), object_quat=rand(n, 4, scale=1.0), reference_pos=rand(n, 3),
                  reference_quat=rand(n, 4, scale=1.0), initial_pos=rand(n, 3), track_target=rand(n, 3),
                  stage2=(torch.arange(n) % 2 == 0).to(device), action=rand(n, 22, scale=0.5))
    config = RewardConfig(gate="or", scales=RewardScales(action=0.5))
    out = side_reward(config, **inputs)
    for key, tensor in out.items():
        assert tensor.shape == (n,) and tensor.device.type == device, key
        assert torch.isfinite(tensor.double()).all(), key
    assert out["r_total"].dtype == torch.float32
    for i in range(n):  # every env is scored on its own rows only
        single = side_reward(config, **{k: v[i:i + 1] for k, v in inputs.items()})
        torch.testing.assert_close(single["r_total"], out["r_total"][i:i + 1])


def test_the_contact_term_pays_a_palm_at_the_grasp_centre_with_its_own_weight():
    """r_contact (one TERMS entry and its scale): 1 while the palm is within contact_distance of the grasp centre,
    paid like r_align; weight 0 by default, so the default total does not change."""
    from bidexhd.sim.env_config import EnvConfig, apply_overrides

    default = side_reward(RewardConfig(), **scene())  # the wrist is 0.1 m from the centre
    near = RewardConfig(contact_distance=0.125)
    assert value(default, "r_contact") == 0.0 and value(side_reward(near, **scene()), "r_contact") == 1.0
    assert value(side_reward(near, **scene()), "r_total") == value(default, "r_total")  # weight 0
    weighted = apply_overrides(EnvConfig(), {"reward.scales.contact": "2", "reward.contact_distance": "0.125"}).reward
    out = side_reward(weighted, **scene())
    assert value(out, "r_align") == pytest.approx(value(default, "r_align") + 2.0)
    assert value(out, "r_total") == pytest.approx(value(default, "r_total") + 2.0)
    weighted.use_stage1 = False
    assert value(side_reward(weighted, **scene()), "r_contact") == 0.0  # a stage-1 term


def test_the_action_term_prices_every_step_away_from_zero_action_with_its_own_weight():
    """r_action = −mean a² (in residual mode, the distance from the replay): weight 0 by default, paid in both
    stages, outside r_align, and with the stage-1 ablation too."""
    default = side_reward(RewardConfig(), **scene())
    assert value(side_reward(RewardConfig(), **scene(action=t((0.0,) * 4))), "r_action") == 0.0
    weighted = RewardConfig(scales=RewardScales(action=2.0))
    for stage2 in (True, False):
        base = side_reward(RewardConfig(), **scene(stage2=torch.tensor([stage2])))
        out = side_reward(weighted, **scene(stage2=torch.tensor([stage2])))
        assert value(out, "r_align") == value(base, "r_align")
        assert value(out, "r_total") == pytest.approx(value(base, "r_total") - 2.0 * 0.3125)
    assert value(default, "r_total") == pytest.approx(value(side_reward(weighted, **scene()), "r_total") + 0.625)
    ablated = RewardConfig(scales=RewardScales(action=2.0), use_stage1=False)
    assert value(side_reward(ablated, **scene()), "r_action") == pytest.approx(-0.3125)


def test_the_object_speed_term_prices_a_moving_object_in_stage_1_only():
    """r_object_speed = −‖v‖ (a term with its own input, measured from the state read in reward.row_inputs): weight
    0 by default, paid in stage 1 only, inside r_align."""
    moving = dict(object_linvel=t((0.3, 0.0, 0.4)))
    weighted = RewardConfig(scales=RewardScales(object_speed=2.0))
    assert value(side_reward(RewardConfig(), **scene(**moving)), "r_object_speed") == 0.0  # stage 2
    before = dict(stage2=torch.tensor([False]))
    base = side_reward(RewardConfig(), **scene(**before, **moving))
    out = side_reward(weighted, **scene(**before, **moving))
    assert value(out, "r_object_speed") == pytest.approx(-0.5)
    assert value(out, "r_align") == pytest.approx(value(base, "r_align") - 1.0)
    assert value(side_reward(weighted, **scene(**before)), "r_object_speed") == 0.0  # at rest
    ablated = RewardConfig(scales=RewardScales(object_speed=2.0), use_stage1=False)
    assert value(side_reward(ablated, **scene(**before, **moving)), "r_object_speed") == 0.0


def test_the_kernel_parameters_are_generated_from_every_config_field():
    from dataclasses import fields

    from bidexhd.sim.reward import TERMS, kernel_params

    params = kernel_params(RewardConfig(gate="or", quat_distance="cosine", scales=RewardScales(lift=2.5)))
    assert params._fields == tuple(f.name for f in fields(RewardConfig))
    assert (params.gate, params.quat_distance) == (1, 1) and params.scales[[t.name for t in TERMS].index("lift")] == 2.5
    with pytest.raises(ValueError, match=r"RewardConfig\.gate 'xor' is not one of and, or"):
        kernel_params(RewardConfig(gate="xor"))


def test_align_to_track_measures_lift_and_bonus_against_the_tracking_target_in_stage_2_only():
    config = RewardConfig(align_to_track=True)
    # the object sits on its tracking target, turned like it: full r_pos, no quaternion penalty, the bonus at 0
    out = side_reward(config, **scene(object_pos=t((0, 0, 0.25)), track_quat=t((1, 0, 0, 0))))
    assert value(out, "r_lift") == pytest.approx(1.0)
    assert value(out, "r_bonus") == pytest.approx(1.0)
    assert value(out, "d_ref") == pytest.approx(0.0)
    # in stage 1 the option changes nothing: x̂_0 and q̂_0 as in the paper
    stage1 = dict(stage2=torch.tensor([False]), track_quat=t((1, 0, 0, 0)))
    paper = side_reward(RewardConfig(), **scene(**stage1))
    ours = side_reward(config, **scene(**stage1))
    for key in ("r_lift", "r_bonus", "r_align", "d_ref", "d_quat"):
        assert value(ours, key) == pytest.approx(value(paper, key)), key
    with pytest.raises(ValueError, match="track_quat"):
        side_reward(config, **scene())
