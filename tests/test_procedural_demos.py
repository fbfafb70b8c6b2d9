"""Procedural demonstrations: valid, deterministic, physically plausible and collision-free."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from bidexhd.assets.procedural_meshes import PROCEDURAL_CLASSES, inside_any, procedural_mesh
from bidexhd.assets.registry import AssetRegistry
from bidexhd.datasets.procedural import ACTIONS, PROCEDURAL_TRIPLETS, generate_demonstration, generate_suite
from bidexhd.demonstrations.format import META_KEYS
from bidexhd.utils.rotations import quat_to_matrix


@pytest.fixture(scope="module")
def suite():
    return generate_suite(num_per_triplet=2, seed=0)


def _mesh_names(demo):
    return demo.meta["tool_mesh"].split(":")[1], demo.meta["object_mesh"].split(":")[1]


def _world(points, pos, quat):
    return np.einsum("nij,kj->nki", quat_to_matrix(quat), points) + pos[:, None]


def _local(points, pos, quat):
    """World points (N, K, 3) into the body frame at each frame."""
    return np.einsum("nji,nkj->nki", quat_to_matrix(quat), points - pos[:, None])


def _grasped(pos):
    """Frames where a body is off its resting pose, i.e. carried by its hand."""
    return np.flatnonzero(np.linalg.norm(pos - pos[0], axis=1) > 1e-4)


def test_triplets_match_the_paper():
    assert len(PROCEDURAL_TRIPLETS) == len(set(PROCEDURAL_TRIPLETS)) == 16
    assert Counter(a for a, _, _ in PROCEDURAL_TRIPLETS) == {
        "dust": 2, "empty": 5, "pour in some": 5, "put out": 2, "skim off": 1, "smear": 1}
    assert {c for _, t, o in PROCEDURAL_TRIPLETS for c in (t, o)} <= set(PROCEDURAL_CLASSES)
    assert set(ACTIONS) == {a for a, _, _ in PROCEDURAL_TRIPLETS}


def test_suite_validates_with_complete_meta(suite):
    registry = AssetRegistry()
    assert len(suite) == 32 and len({d.name for d in suite}) == 32
    for demo in suite:
        demo.validate(registry.can_resolve)
        assert set(META_KEYS) <= set(demo.meta)
        assert demo.meta["source"] == "procedural" and demo.meta["license"] == "Apache-2.0 (generated)"
        assert demo.meta["mirrored"] == {"left": False, "right": False}
        assert demo.triplet in PROCEDURAL_TRIPLETS
        assert demo.meta["tool_mesh"].startswith(f"procedural:{demo.meta['tool']}")
        assert demo.name == (f"procedural_{demo.meta['action'].replace(' ', '_')}_{_mesh_names(demo)[0]}_"
                             f"{_mesh_names(demo)[1]}_seed{demo.name[-1]}")
        assert 3.0 <= demo.num_frames / demo.fps <= 6.0
        assert demo.left_keypoints21 is None and demo.right_keypoints21 is None


def test_suite_covers_several_instances_per_triplet(suite):
    for k in range(len(PROCEDURAL_TRIPLETS)):
        tools, objects = zip(*(_mesh_names(d) for d in suite[2 * k: 2 * k + 2]), strict=True)
        assert len(set(tools)) == 2 and len(set(objects)) == 2
        assert all(t != o for t, o in zip(tools, objects, strict=True))


def test_deterministic_and_seed_dependent():
    a = generate_demonstration("dust", "brush_1", "pan", seed=3)
    b = generate_demonstration("dust", "brush_1", "pan", seed=3)
    c = generate_demonstration("dust", "brush_1", "pan", seed=4)
    assert a.name == "procedural_dust_brush_1_pan_seed3"
    for key, value in a.arrays().items():
        assert np.array_equal(value, b.arrays()[key]), key
    assert a.num_frames != c.num_frames or not np.allclose(a.tool_pos, c.tool_pos)
    assert not np.allclose(a.tool_pos[0], c.tool_pos[0])


def test_fps_sets_the_sampling_not_the_duration():
    slow = generate_demonstration("smear", "glue_gun", "plate_1", seed=0, fps=30.0)
    fast = generate_demonstration("smear", "glue_gun", "plate_1", seed=0, fps=60.0)
    assert fast.meta["fps"] == 60.0
    assert abs(fast.num_frames / 60.0 - slow.num_frames / 30.0) < 0.05
    common = min(slow.num_frames, len(fast.tool_pos[::2]))
    assert np.allclose(fast.tool_pos[::2][:common], slow.tool_pos[:common], atol=1e-9)


def test_rejects_unknown_inputs():
    with pytest.raises(ValueError):
        generate_demonstration("juggle", "cup", "bowl", 0)
    with pytest.raises(ValueError):
        generate_demonstration("empty", "mug", "bowl", 0)


def test_layout_and_resting_start(suite):
    for demo in suite:
        tool_name, obj_name = _mesh_names(demo)
        assert 0.15 <= demo.tool_pos[0, 0] <= 0.3 and -0.3 <= demo.object_pos[0, 0] <= -0.15, demo.name
        assert abs(demo.tool_pos[0, 1]) <= 0.025 and abs(demo.object_pos[0, 1]) <= 0.025
        for name, pos, quat in ((tool_name, demo.tool_pos, demo.tool_quat),
                                (obj_name, demo.object_pos, demo.object_quat)):
            vertices = procedural_mesh(name)[0].vertices
            for frame in (0, -1):
                lowest = _world(vertices, pos[[frame]], quat[[frame]])[0, :, 2].min()
                assert abs(lowest) < 2e-3, (demo.name, name, frame)
        # The hands start above the table, ~25 cm from where they grasp.
        for wrist, body_pos in ((demo.right_wrist_pos, demo.tool_pos),
                                (demo.left_wrist_pos, demo.object_pos)):
            grasp_frame = _grasped(body_pos)[0] - 1
            assert 0.2 < np.linalg.norm(wrist[0] - wrist[grasp_frame]) < 0.3
            assert wrist[0, 2] > 0.1


def test_idle_then_motion_and_lift(suite):
    for demo in suite:
        distance = np.linalg.norm(demo.tool_pos - demo.object_pos, axis=1)
        idle = int(0.3 * demo.fps)
        assert np.ptp(distance[:idle]) < 1e-9
        assert np.ptp(distance) > 0.05, demo.name
        vertices = procedural_mesh(_mesh_names(demo)[0])[0].vertices
        lowest = _world(vertices, demo.tool_pos, demo.tool_quat)[..., 2].min(axis=1)
        assert lowest.max() > 0.05, demo.name
        assert (lowest > -1e-3).all()  # never below the table top
        obj_lift = demo.object_pos[:, 2] - demo.object_pos[0, 2]
        assert 0.015 < obj_lift.max() < 0.04


def test_hands_stay_above_the_table(suite):
    for demo in suite:
        for points in (demo.left_fingertips, demo.right_fingertips,
                       demo.left_wrist_pos, demo.right_wrist_pos):
            assert points[..., 2].min() > 0.0, demo.name


def test_pouring_tilts_toward_the_target(suite):
    for demo in suite:
        if demo.meta["action"] not in ("pour in some", "empty"):
            continue
        up = quat_to_matrix(demo.tool_quat)[:, :, 2]
        tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1, 1)))
        low, high = (60, 80) if demo.meta["action"] == "pour in some" else (85, 100)
        assert low - 1 <= tilt.max() <= high + 1, demo.name
        peak = int(np.argmax(tilt))
        toward = demo.object_pos[peak, :2] - demo.tool_pos[0, :2]
        assert up[peak, :2] @ toward > 0  # the opening faces the target side


def test_hand_frames_are_rotations_and_palms_face_objects(suite):
    for demo in suite:
        for wrist_pos, wrist_quat, body_pos in ((demo.right_wrist_pos, demo.right_wrist_quat, demo.tool_pos),
                                                (demo.left_wrist_pos, demo.left_wrist_quat, demo.object_pos)):
            assert np.allclose(np.linalg.norm(wrist_quat, axis=1), 1.0, atol=1e-9)
            rot = quat_to_matrix(wrist_quat)
            assert np.allclose(rot @ rot.transpose(0, 2, 1), np.eye(3), atol=1e-9)
            assert np.allclose(np.linalg.det(rot), 1.0)
            held = _grasped(body_pos)
            palm_to_body = np.einsum("ni,ni->n", body_pos[held] - wrist_pos[held], rot[held][:, :, 2])
            assert (palm_to_body > 0).all(), demo.name
        assert (np.einsum("ni,ni->n", demo.tool_quat[1:], demo.tool_quat[:-1]) > 0).all()


def test_grasped_bodies_move_rigidly_with_hands_and_fingertips_touch(suite):
    for demo in suite[::2]:
        for name, pos, quat, wrist_pos, wrist_quat, tips in (
            (_mesh_names(demo)[0], demo.tool_pos, demo.tool_quat, demo.right_wrist_pos,
             demo.right_wrist_quat, demo.right_fingertips),
            (_mesh_names(demo)[1], demo.object_pos, demo.object_quat, demo.left_wrist_pos,
             demo.left_wrist_quat, demo.left_fingertips),
        ):
            held = _grasped(pos)
            assert len(held) > demo.fps  # carried for more than a second
            wrist_local = _local(wrist_pos[held, None], pos[held], quat[held])[:, 0]
            tips_local = _local(tips[held], pos[held], quat[held])
            assert np.ptp(wrist_local, axis=0).max() < 1e-9 and np.ptp(tips_local, axis=0).max() < 1e-9
            relative = quat_to_matrix(quat[held]).transpose(0, 2, 1) @ quat_to_matrix(wrist_quat[held])
            assert np.ptp(relative, axis=0).max() < 1e-9
            visual, pieces, _ = procedural_mesh(name)
            _, distance, _ = trimesh.proximity.closest_point(visual, tips_local[0])
            assert distance.max() < 0.025, (demo.name, name, distance)
            assert not inside_any(pieces, tips_local[0]).any()
            assert 0.05 < np.linalg.norm(tips_local[0] - wrist_local[0], axis=1).max() < 0.2


def test_tool_and_object_never_interpenetrate(suite):
    for demo in suite[::2]:
        tool_name, obj_name = _mesh_names(demo)
        tool_mesh, obj_mesh = procedural_mesh(tool_name)[0], procedural_mesh(obj_name)[0]
        tool_points = trimesh.sample.sample_surface(tool_mesh, 3000, seed=7)[0]
        obj_points = trimesh.sample.sample_surface(obj_mesh, 3000, seed=7)[0]
        # Frames whose bounding spheres are more than 1 cm apart cannot be in contact.
        reach = sum(np.linalg.norm(m.vertices, axis=1).max() for m in (tool_mesh, obj_mesh))
        near = np.linalg.norm(demo.tool_pos - demo.object_pos, axis=1) < reach + 0.01
        frames = np.flatnonzero(near)
        assert len(frames) > 0, demo.name  # the tool does get carried over the target
        # Everything in the object's frame, so one KD-tree serves all frames.
        tool_in_obj = _local(_world(tool_points, demo.tool_pos[frames], demo.tool_quat[frames]),
                             demo.object_pos[frames], demo.object_quat[frames])
        distance, _ = cKDTree(obj_points).query(tool_in_obj.reshape(-1, 3), distance_upper_bound=0.011)
        assert distance.min() > 0.01, demo.name
