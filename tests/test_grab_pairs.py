import numpy as np

from bidexhd.cli.main import main
from bidexhd.datasets import grab
from bidexhd.datasets.grab_pairs import (
    HAND_HAND_CLEARANCE,
    OBJECT_CLEARANCE,
    frozen,
    grasp_onset,
    pair_clips,
)
from bidexhd.demonstrations import load_demonstration


def test_pair_is_aligned_mirrored_and_collision_free(registry):
    right, left = grab.load_clip("cup_pour1"), grab.load_clip("mug_lift")
    demo, placement = pair_clips(right, left, registry)
    demo.validate(registry.can_resolve)
    assert placement.object_clearance > OBJECT_CLEARANCE
    assert placement.hand_hand_clearance > HAND_HAND_CLEARANCE
    assert demo.meta["object_mesh"] == "grab:mug@mirrored" and demo.meta["mirrored"]["left"]
    # aligned at grasp onset: both objects start rising within a frame of each other
    def onset(z):
        return int(np.flatnonzero(z > z[0] + 0.01)[0])
    assert abs(onset(demo.tool_pos[:, 2]) - onset(demo.object_pos[:, 2])) <= 1
    assert onset(demo.tool_pos[:, 2]) == max(grasp_onset(right), grasp_onset(left))
    # tool on the right (+x), object on the left (-x), each hand outside its object
    assert demo.tool_pos[0, 0] > 0 > demo.object_pos[0, 0]
    assert demo.right_wrist_pos[0, 0] > demo.tool_pos[0, 0] and demo.left_wrist_pos[0, 0] < demo.object_pos[0, 0]


def test_single_clip_export_rests_the_idle_hand(tmp_path, registry):
    out = tmp_path / "X.npz"
    assert main(["data", "export", "--source", "grab", "--clip", "mug_lift", "--side", "right",
                 "--out", str(out)]) == 0
    demo = load_demonstration(out)
    assert demo.meta["idle_side"] == "left" and "rest" in demo.meta["idle_note"]
    for key, value in demo.arrays().items():
        assert np.isfinite(value).all(), key
    assert np.ptp(demo.left_wrist_pos, axis=0).max() == 0.0  # the idle hand holds still
    assert np.ptp(demo.object_pos, axis=0).max() == 0.0
    assert demo.tool_pos[:, 2].max() - demo.tool_pos[0, 2] > 0.05
    assert frozen(grab.load_clip("mug_lift")).name == "mug_lift@rest"
