"""The GRAB adapter on the real clips shipped in envpool-assets-mujoco-large."""

import numpy as np
import pytest

from bidexhd.datasets import grab
from bidexhd.datasets.grab_quality import clip_quality
from bidexhd.datasets.surface import SurfaceSampler


def test_clip_inventory():
    clips = grab.list_clips()
    assert len(clips) == 94 and "fryingpan_cook2" not in clips
    assert "fryingpan_cook2" in grab.list_clips(include_unusable=True)
    assert grab.split_clip_name("mug_drink3") == ("mug", "drink")
    with pytest.raises(grab.GrabClipError, match="no mesh"):
        grab.load_clip("fryingpan_cook2")
    with pytest.raises(grab.GrabClipError, match="no such GRAB clip"):
        grab.load_clip("teacup_fly9")


def test_forward_kinematics_puts_fingertips_on_the_object(registry):
    clip = grab.load_clip("mug_lift")
    assert clip.keypoints21.shape == (clip.num_frames, 21, 3)
    assert np.allclose(np.linalg.norm(clip.object_quat, axis=1), 1.0)
    surface = SurfaceSampler(registry.load("grab:mug").visual)
    lifted = clip.object_pos[:, 2] > clip.object_pos[0, 2] + 0.03
    tip_distance = surface.distances(clip.fingertips[lifted], clip.object_pos[lifted], clip.object_quat[lifted])
    assert np.median(tip_distance.min(axis=1)) < 0.01
    # the wrist starts about where the note says: (0.125, -0.266, 0.148) +- 5 cm
    assert np.linalg.norm(clip.wrist_pos[0] - [0.125, -0.266, 0.148]) < 0.1
    wrist_to_middle_tip = np.linalg.norm(clip.keypoints21[0, 12] - clip.keypoints21[0, 0])
    assert 0.12 < wrist_to_middle_tip < 0.22


@pytest.mark.parametrize("name", ["mug_lift", "knife_lift", "wineglass_lift"])
def test_height_conventions_put_objects_on_the_table(registry, name):
    """0.035 m body offset, none for 6-number object_init files, the wineglass shift."""
    clip = grab.load_clip(name)
    piece_points = np.vstack(registry.load(f"grab:{clip.object_name}").convex_pieces)
    from bidexhd.utils.rotations import rotate

    lowest = clip.object_pos[0, 2] + rotate(clip.object_quat[0], piece_points)[:, 2].min()
    assert abs(lowest) < 0.01


def test_quality_filter_passes_good_clips_and_rejects_the_weak_one(registry):
    assert clip_quality(grab.load_clip("cup_pour1"), registry).passed
    weak = clip_quality(grab.load_clip("hammer_use1"), registry)
    assert not weak.passed and weak.share_held < 0.2
    assert "tips within 2 cm" in weak.reason()
