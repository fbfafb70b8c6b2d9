import numpy as np
import trimesh

from bidexhd.tasks.grasp_centre import geometric_centre, grasp_centre, surface_samples
from bidexhd.utils.rotations import axis_angle_to_quat, rotate


def test_grasp_centre_sits_where_the_hand_is_and_moves_with_the_object():
    box = trimesh.creation.box(extents=(0.2, 0.04, 0.04))  # a handle-like bar along x
    samples = surface_samples(box, 1024, seed=0)
    # hand around the +x end of the bar, object rotated and translated in the world
    quat = axis_angle_to_quat(np.array([0.0, 0.0, np.pi / 3]))
    pos = np.array([0.3, -0.2, 0.8])
    hand_local = np.array([0.09, 0.0, 0.03])
    tips_local = hand_local + np.array([[0.0, 0.02, -0.03], [0.0, -0.02, -0.03], [0.01, -0.02, -0.03],
                                        [-0.01, -0.02, -0.03]])
    centre = grasp_centre(samples, rotate(quat, hand_local) + pos, rotate(quat, tips_local) + pos, pos, quat, 50)
    assert centre[0] > 0.07  # near the grasped end, in the object frame
    assert np.linalg.norm(centre[1:]) < 0.03
    assert np.linalg.norm(geometric_centre(samples)) < 0.01


def test_sampling_is_seeded():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    np.testing.assert_array_equal(surface_samples(box, 64, 3), surface_samples(box, 64, 3))
    assert not np.array_equal(surface_samples(box, 64, 3), surface_samples(box, 64, 4))
