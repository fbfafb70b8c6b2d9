import numpy as np

from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.keyframes import find_key_frames, hands_at_objects, smooth
from factories import make_demo


def test_reference_is_the_first_sudden_distance_change():
    demo = make_demo(num_frames=80, lift_start=30)
    keys = find_key_frames(demo, TaskBuildConfig())
    assert keys.reference_rule == "distance-change"
    distance = np.linalg.norm(demo.tool_pos - demo.object_pos, axis=1)
    raw_first_change = int(np.flatnonzero(np.abs(distance - distance[0]) > 0.01)[0])
    assert raw_first_change > 30
    assert abs(keys.reference - raw_first_change) <= 1  # smoothing shifts it by at most half a window
    assert keys.end in (70, 71)  # the motion finishes at frame 70


def test_rigidly_moving_pair_falls_back_to_the_object_rise():
    demo = make_demo(num_frames=50, lift_start=10)
    lift = np.clip(np.arange(50) - 20, 0, None)[:, None] * np.array([0, 0, 0.004])
    demo.tool_pos = np.repeat(demo.tool_pos[:1], 50, axis=0) + lift
    demo.object_pos = demo.object_pos + lift  # same motion: the distance never changes
    keys = find_key_frames(demo, TaskBuildConfig())
    assert keys.reference_rule == "object-rise"
    assert 21 <= keys.reference <= 25


def test_static_demonstration_uses_the_fraction_fallback():
    demo = make_demo(num_frames=50)
    demo.tool_pos = np.repeat(demo.tool_pos[:1], 50, axis=0)
    keys = find_key_frames(demo, TaskBuildConfig(fallback_fraction=0.2))
    assert (keys.reference, keys.reference_rule) == (9, "fraction")
    assert keys.end >= keys.reference


def test_smoothing_keeps_length_and_constant_signals():
    values = np.ones((20, 3))
    np.testing.assert_allclose(smooth(values, 5), values)
    assert smooth(np.arange(20.0)[:, None], 5).shape == (20, 1)


def test_an_object_that_slides_before_the_hands_arrive_does_not_mark_the_reference():
    demo = make_demo(num_frames=80, lift_start=40)
    demo.object_pos = demo.object_pos + (np.arange(80) >= 5)[:, None] * np.array([0.03, 0.0, 0.0])
    assert find_key_frames(demo, TaskBuildConfig()).reference <= 6  # the paper's rule alone: the slide
    at_objects = np.arange(80) >= 25
    keys = find_key_frames(demo, TaskBuildConfig(), at_objects)
    assert (keys.reference, keys.reference_rule) == (25, "distance-change-at-objects")
    never = find_key_frames(demo, TaskBuildConfig(), np.zeros(80, bool))
    assert never.reference_rule == "distance-change" and never.reference <= 6  # no touch at all: the paper's rule


def test_hands_at_objects_measures_fingertips_to_the_surface_in_the_object_frame():
    demo = make_demo(num_frames=3)
    demo.tool_quat[:] = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # 90° about z
    demo.tool_pos[:], demo.object_pos[:] = [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]
    demo.left_fingertips[:] = [-1.0, 0.0, 0.0]
    demo.right_fingertips[:] = [1.01, 0.0, 0.0]
    demo.right_fingertips[1] = [0.99, 0.0, 0.0]  # the mirror image: off by 2 cm
    demo.right_fingertips[2, 1:] += 0.1  # one fingertip touching is enough
    tool_samples = np.array([[0.0, -0.01, 0.0]])  # the tool's -y: world +x after the turn
    object_samples = np.zeros((1, 3))
    assert hands_at_objects(demo, tool_samples, object_samples, 0.005).tolist() == [True, False, True]
    demo.left_fingertips[2] += 0.01
    assert not hands_at_objects(demo, tool_samples, object_samples, 0.005)[2]  # both hands must touch
