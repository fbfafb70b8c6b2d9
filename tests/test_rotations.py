import numpy as np
from scipy.spatial.transform import Rotation

from bidexhd.demonstrations.hand_frame import hand_frame_from_keypoints
from bidexhd.utils import rotations as rot


def random_quats(n, seed=0):
    return rot.from_scipy(Rotation.random(n, random_state=seed), (n,))


def test_matrix_round_trip_and_wxyz_order():
    q = random_quats(8)
    np.testing.assert_allclose(rot.matrix_to_quat(rot.quat_to_matrix(q)), rot.canonical(q), atol=1e-12)
    # 90 degrees about z, written w-x-y-z
    quarter = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(rot.rotate(quarter, [1.0, 0, 0]), [0, 1, 0], atol=1e-12)


def test_multiply_matches_matrix_product():
    a, b = random_quats(5, 1), random_quats(5, 2)
    np.testing.assert_allclose(rot.quat_to_matrix(rot.quat_multiply(a, b)),
                               rot.quat_to_matrix(a) @ rot.quat_to_matrix(b), atol=1e-12)
    np.testing.assert_allclose(rot.quat_distance(a, a), 0.0, atol=1e-6)
    half_turn = np.array([0.0, 1.0, 0.0, 0.0])
    assert np.isclose(rot.quat_distance(np.array([1.0, 0, 0, 0]), half_turn), np.pi)


def test_mirrored_object_pose_matches_mirrored_points():
    q = random_quats(6, 3)
    local = np.random.default_rng(0).normal(size=(6, 3))
    world = rot.rotate(q, local)
    mirrored_q = rot.mirror_object_rotation(q)
    # a point of the mirrored mesh (x negated) under the mirrored pose lands on the mirrored world point
    np.testing.assert_allclose(rot.rotate(mirrored_q, rot.mirror_points(local)), rot.mirror_points(world),
                               atol=1e-12)


def test_hand_frame_axes_and_mirror_consistency():
    # right hand, palm down, fingers forward (+y): index on the -x side
    wrist = np.zeros(3)
    index, middle, little = np.array([-0.02, 0.08, 0]), np.array([0.0, 0.085, 0]), np.array([0.03, 0.07, 0])
    m = rot.quat_to_matrix(hand_frame_from_keypoints(wrist, index, middle, little, "right"))
    np.testing.assert_allclose(m[:, 0], [0, 1, 0], atol=1e-12)  # x toward the fingers
    np.testing.assert_allclose(m[:, 2], [0, 0, -1], atol=1e-12)  # palm normal points down, out of the palm
    assert np.isclose(np.linalg.det(m), 1.0)
    # the mirrored (left) hand keeps fingers forward and palm down
    left = rot.quat_to_matrix(hand_frame_from_keypoints(*(rot.mirror_points(p) for p in (wrist, index, middle,
                                                                                          little)), "left"))
    np.testing.assert_allclose(left[:, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(left[:, 2], [0, 0, -1], atol=1e-12)
