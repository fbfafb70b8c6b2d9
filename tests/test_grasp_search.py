"""The physical grasp search (sim/grasp_search.py) and the adjusted references it chooses, on real GRAB tasks."""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bidexhd.sim import grasp_placement as placement
from bidexhd.sim import leap_constants as leap
from bidexhd.sim import reference_hands as rh
from bidexhd.sim import reference_poses as poses
from bidexhd.sim.grasp_search import EpisodePaths, GraspAdjust, GraspSearchConfig, replay_costs, search_grasps
from bidexhd.sim.scene import build_scenes
from bidexhd.tasks.taskset import TaskSet
from factories import knife_taskset_file

SMALL = GraspSearchConfig(enabled=True, candidates=4, rounds=2, hold_steps=5)


@functools.cache
def taskset() -> TaskSet:
    return TaskSet.load(knife_taskset_file(2))


@functools.cache
def scene_and_task(index: int = 0):
    task = taskset().tasks[index]
    return build_scenes(taskset(), None, [task])[0], task


def _builder(config: rh.ReferenceConfig):
    """The adjusted reference of task 0, as build_reference assembles it for the search."""
    scene, task = scene_and_task()
    retargeter = rh.Retargeter(scene, config.retarget)
    joints = retargeter.retarget(task).joints
    f = rh.tracking_frequency(1.0 / scene.config.control_dt, task.fps)
    solver = rh.wrist_solver(scene, task, joints, retargeter, f, config)
    return solver, lambda adjusts: rh._assemble(solver.scene, task, joints, solver, f, config, adjusts)


def test_the_identity_adjust_is_the_human_grasp_and_an_offset_moves_every_tracked_palm():
    config = rh.ReferenceConfig(smoothing_sigma=0.0, max_velocity=(1e3, 1e3, 1e3), max_acceleration=(1e3, 1e3, 1e3))
    solver, build = _builder(config)
    scene, task = scene_and_task()
    plain = rh.build_reference(scene, task, config)
    human = build({s: GraspAdjust() for s in leap.SIDES})
    np.testing.assert_array_equal(human.stage1, plain.stage1)
    np.testing.assert_array_equal(human.track, plain.track)
    offset = np.eye(4)
    offset[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.1]).as_matrix()
    offset[:3, 3] = [0.01, -0.02, 0.005]
    moved = build({"left": GraspAdjust(), "right": GraspAdjust(offset, closure=0.1)})
    np.testing.assert_array_equal(moved.track[:, 0], human.track[:, 0])  # the other side is untouched
    for k in range(0, len(human.track), 7):
        expected = solver.palm("right", human.track[k, 1]) @ offset
        got = solver.palm("right", moved.track[k, 1])
        np.testing.assert_allclose(got[:3, 3], expected[:3, 3], atol=2e-3)
        assert Rotation.from_matrix(got[:3, :3].T @ expected[:3, :3]).magnitude() < 2e-2
    flexion, others = rh.FLEXION, np.setdiff1d(np.arange(leap.WRIST_DOF, leap.SIDE_DOF), rh.FLEXION)
    low, high = scene.right.ctrl_range[:, 0], scene.right.ctrl_range[:, 1]
    closed = np.clip(human.track[:, 1, flexion] + 0.1, low[flexion], high[flexion])
    np.testing.assert_allclose(moved.track[:, 1, flexion], closed, atol=1e-9)
    np.testing.assert_allclose(moved.track[:, 1, others], human.track[:, 1, others], atol=1e-9)


def test_replay_costs_follow_the_stage_clock_and_charge_a_late_switch():
    scene, _ = scene_and_task()
    sides = [scene.sides[s] for s in leap.SIDES]
    still = np.stack([scene.initial_qpos[s.qpos_adr] for s in sides])[None].repeat(30, 0)  # (30, 2, 22): hold
    resting = np.stack([scene.initial_qpos[s.object_qpos_adr : s.object_qpos_adr + 3] for s in sides])
    config = GraspSearchConfig(hold_steps=5, u=10)
    on_path = EpisodePaths(lambda rows: np.repeat(resting[None], rows, 0), np.repeat(resting[None], 5, 0), resting, 1)
    costs = replay_costs(scene, [(still, still)], on_path, config)
    assert costs.shape == (1, 2) and costs.max() < 5e-3  # held still, the resting objects stay on their paths
    # the switch comes after u = 10 steps within ε; then 5 tracked steps, the left path 10 cm up: 5 of 15 steps off
    raised = replace(on_path, track=on_path.track + np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0]]))
    left, right = replay_costs(scene, [(still, still)], raised, config)[0]
    assert left == pytest.approx(5 * 0.1 / 15, abs=2e-3) and right < 5e-3
    # x̂_0 out of reach: no switch; the 5 steps after the 30 + 5 allowed cost ε_succ each, over 35 + 5 steps
    unreachable = replace(on_path, reference=resting + 1.0)
    late = replay_costs(scene, [(still, still)], unreachable, config)[0]
    np.testing.assert_allclose(late, 5 * config.eps_succ / 40, atol=2e-3)


def test_perturbed_starts_move_only_the_objects_and_a_candidate_costs_its_mean_over_them():
    from bidexhd.sim.grasp_search import perturbed_starts

    scene, _ = scene_and_task()
    config = GraspSearchConfig(hold_steps=5, u=10, starts=4, start_noise=0.01)
    starts = perturbed_starts(scene, config)
    assert starts.shape == (4, scene.model.nq)
    np.testing.assert_array_equal(starts[0], scene.initial_qpos)
    moved = np.flatnonzero((starts[1:] != scene.initial_qpos).any(axis=0))
    xy = [scene.sides[s].object_qpos_adr + i for s in leap.SIDES for i in (0, 1)]
    assert sorted(moved) == sorted(xy) and np.abs(starts[1:] - scene.initial_qpos).max() <= 0.01
    np.testing.assert_array_equal(perturbed_starts(scene, config), starts)  # the same starts for every search
    sides = [scene.sides[s] for s in leap.SIDES]
    still = np.stack([scene.initial_qpos[s.qpos_adr] for s in sides])[None].repeat(30, 0)
    resting = np.stack([scene.initial_qpos[s.object_qpos_adr : s.object_qpos_adr + 3] for s in sides])
    on_path = EpisodePaths(lambda rows: np.repeat(resting[None], rows, 0), np.repeat(resting[None], 5, 0), resting, 1)
    each = np.stack([replay_costs(scene, [(still, still)], on_path, config, starts[i : i + 1])[0] for i in range(4)])
    # held still, each object rests where it was put: its cost is that start's offset from the path
    offsets = np.stack([[np.linalg.norm(starts[i, a : a + 2] - scene.initial_qpos[a : a + 2])
                         for a in (s.object_qpos_adr for s in sides)] for i in range(4)])
    np.testing.assert_allclose(each, offsets, atol=3e-3)
    assert offsets[1:].min() > 0 and each[0].max() < 3e-3
    together = replay_costs(scene, [(still, still), (still, still)], on_path, config, starts)
    np.testing.assert_allclose(together, np.repeat(each.mean(axis=0)[None], 2, 0), atol=1e-9)


def test_perturbed_starts_enter_the_cache_key_only_when_used():
    scene, task = scene_and_task()

    def key(**search) -> str:
        return rh.cache_key(taskset(), task, scene, rh.ReferenceConfig(grasp_search=GraspSearchConfig(**search)))

    exact = key(enabled=True)
    assert key(enabled=True, start_noise=0.02) == exact  # unused, so references searched before keep their keys
    assert key(enabled=True, starts=4) != exact != key(enabled=True, starts=4, start_noise=0.02)
    assert "starts" not in GraspSearchConfig().keyed() and GraspSearchConfig(starts=4).keyed()["starts"] == 4
    with pytest.raises(ValueError, match="starts"):
        GraspSearchConfig(starts=0)


def test_the_search_never_chooses_worse_than_the_human_grasp_and_is_reproducible():
    scene, task = scene_and_task()
    config = rh.ReferenceConfig(grasp_search=SMALL)
    solver, build = _builder(config)
    scene = solver.scene  # the search replays on the reference's charted physics
    paths = rh.episode_paths(scene, task, config)
    adjusts, summary = search_grasps(scene, lambda a: rh._rows(build(a)), paths, SMALL)
    for side in leap.SIDES:
        assert summary[side]["cost_m"] <= summary[side]["human_cost_m"]
        assert np.isfinite(summary[side]["cost_m"])
    again, summary_again = search_grasps(scene, lambda a: rh._rows(build(a)), paths, SMALL)
    assert summary_again == summary
    for side in leap.SIDES:
        np.testing.assert_array_equal(again[side].offset, adjusts[side].offset)
    chosen = rh.build_reference(scene_and_task()[0], task, config)
    assert chosen.valid and chosen.grasp == summary


def test_the_carry_path_starts_at_rest_and_ends_at_the_reference_pose():
    scene, task = scene_and_task()
    for side in leap.SIDES:
        path = rh.carry_object_path(scene, task, side, rh.ReferenceConfig(), 400)
        adr = scene.sides[side].object_qpos_adr
        np.testing.assert_allclose(path[0], scene.initial_qpos[adr : adr + 3])
        np.testing.assert_allclose(path[-1], task.trajectory[f"{leap.HANDED_OBJECT[side]}_pos"][task.reference])
        assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() < 0.02  # a smooth path, no jump


def test_the_cache_keeps_the_chosen_grasp():
    scene, task = scene_and_task(1)
    config = rh.ReferenceConfig(grasp_search=GraspSearchConfig(enabled=True, candidates=3, rounds=1, hold_steps=2))
    miss = rh.reference_hands(taskset(), task, scene, config)
    hit = rh.reference_hands(taskset(), task, scene, config)
    np.testing.assert_array_equal(hit.stage1, miss.stage1)
    np.testing.assert_array_equal(hit.track, miss.track)
    assert hit.grasp == miss.grasp and set(hit.grasp) == set(leap.SIDES)
    plain = rh.reference_hands(taskset(), task, scene)
    assert plain.grasp == {}
    assert rh.cache_key(taskset(), task, scene, config) != rh.cache_key(taskset(), task, scene, rh.ReferenceConfig())


def test_a_searched_grasp_out_of_the_wrists_reach_falls_back_to_the_human_grasp(monkeypatch):
    scene, task = scene_and_task()
    far = np.eye(4)
    far[:3, 3] = 2.0  # 3.5 m from the human palm: no wrist reaches it, so its palms miss every target
    summary = {s: {"human_cost_m": 0.1, "cost_m": 0.05} for s in leap.SIDES}
    monkeypatch.setattr(rh, "search_grasps",
                        lambda *args, **kwargs: ({s: GraspAdjust(offset=far) for s in leap.SIDES}, summary))
    config = rh.ReferenceConfig(grasp_search=SMALL)
    kept = rh.build_reference(scene, task, config)
    human = rh.build_reference(scene, task, rh.ReferenceConfig())
    assert kept.valid and human.valid
    np.testing.assert_array_equal(kept.stage1, human.stage1)
    np.testing.assert_array_equal(kept.track, human.track)
    assert "palms miss their targets" in kept.grasp["fallback"] and kept.grasp["left"] == summary["left"]


def test_reach_moves_first_round_palms_toward_the_object_and_nothing_else():
    from bidexhd.sim.grasp_search import _sample

    towards = np.array([0.0, 0.6, 0.8])
    config = GraspSearchConfig(translation=0.0, rotation=0.0, closure=0.0, reach=0.05)
    rng = np.random.default_rng(0)
    moves = np.array([_sample(rng, GraspAdjust(), config, 1.0, towards).offset[:3, 3] for _ in range(200)])
    along = moves @ towards
    np.testing.assert_allclose(moves, along[:, None] * towards[None], atol=1e-12)  # only along the direction
    assert along.min() >= 0.0 and along.max() <= 0.05 and along.max() > 0.04
    # without a direction (reach off, or later rounds) the draws are the old ones, bit for bit
    plain = GraspSearchConfig()
    a = _sample(np.random.default_rng(3), GraspAdjust(), plain, 1.0)
    b = _sample(np.random.default_rng(3), GraspAdjust(), replace(plain, reach=0.05), 1.0, None)
    np.testing.assert_array_equal(a.offset, b.offset)
    assert a.closure == b.closure


def test_the_direction_to_the_object_points_at_its_centre():
    scene, task = scene_and_task()
    solver, _ = _builder(rh.ReferenceConfig())
    joints = rh.Retargeter(scene, rh.ReferenceConfig().retarget).retarget(task).joints
    towards = placement.towards_objects(task, joints, solver)
    for side in leap.SIDES:
        palm = solver.retargeted_palm(side, joints[side][task.reference])
        key = leap.HANDED_OBJECT[side]
        centre = poses.object_pose(task, side, task.reference) @ np.append(task.centres[f"{key}_geometric_centre"], 1)
        direction = centre[:3] - palm[:3, 3]
        np.testing.assert_allclose(palm[:3, :3] @ towards[side], direction / np.linalg.norm(direction), atol=1e-9)
