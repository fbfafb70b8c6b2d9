import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from bidexhd.assets.registry import AssetRegistry
from bidexhd.datasets.mano import MANO_MODEL_ENV, ManoHand, ManoModelMissingError
from bidexhd.datasets.taco import list_taco_sequences, parse_triplet, read_taco, read_taco_sequence
from bidexhd.demonstrations.format import DemonstrationError
from bidexhd.demonstrations.hand_frame import hand_frame_from_mano_joints
from bidexhd.utils.rotations import quat_to_matrix
from taco_fixture import (
    NUM_FRAMES,
    TARGET_ID,
    TARGET_SIZE_CM,
    TOOL_ID,
    TOOL_SIZE_CM,
    TRIPLET,
    make_taco_root,
    write_hand,
)


@pytest.fixture(scope="module")
def taco(tmp_path_factory):
    return make_taco_root(tmp_path_factory.mktemp("taco"))


@pytest.fixture(scope="module")
def demos(taco):
    return {seq: read_taco_sequence(taco.root, TRIPLET, seq, taco.mano_dir) for seq in taco.sequences}


@pytest.fixture
def broken_copy(taco, tmp_path):
    """A copy of the fixture dataset that a test may break."""
    shutil.copytree(taco.root, tmp_path / "taco")
    return tmp_path / "taco"


def test_parse_triplet():
    assert parse_triplet("(pour in some, teapot, cup)") == ("pour in some", "teapot", "cup")
    assert parse_triplet("(smear, glue gun, plate)") == ("smear", "glue gun", "plate")
    assert parse_triplet("pour, teapot, cup") is None
    assert parse_triplet("(a, b)") is None


def test_list_sequences_and_action_filter(taco):
    assert list_taco_sequences(taco.root) == [(TRIPLET, seq) for seq in taco.sequences]
    assert list_taco_sequences(taco.root, actions=["pour in some"]) == list_taco_sequences(taco.root)
    assert list_taco_sequences(taco.root, actions=["dust"]) == []


def test_sequences_read_and_validate_with_meshes(taco, demos):
    registry = AssetRegistry(taco_root=taco.root)
    for seq, demo in demos.items():
        demo.validate(registry.can_resolve)
        assert demo.num_frames == NUM_FRAMES
        assert demo.triplet == ("pour in some", "teapot", "cup")
        assert demo.name == f"{TRIPLET}/{seq}" and demo.fps == 30
        meta = demo.meta
        assert (meta["tool_mesh"], meta["object_mesh"]) == (f"taco:{TOOL_ID}", f"taco:{TARGET_ID}")
        assert (meta["tool_id"], meta["object_id"]) == (TOOL_ID, TARGET_ID)
        assert meta["source"] == "taco" and meta["mirrored"] == {"left": False, "right": False}
        assert "TACO" in meta["license"] and "MANO" in meta["license"]


def test_object_poses_are_used_as_is_in_metres(taco, demos):
    for seq, demo in demos.items():
        written = taco.written[seq]
        np.testing.assert_allclose(demo.tool_pos, written["tool"][:, :3, 3])
        np.testing.assert_allclose(demo.object_pos, written["target"][:, :3, 3])
        np.testing.assert_allclose(quat_to_matrix(demo.tool_quat), written["tool"][:, :3, :3], atol=1e-9)
        np.testing.assert_allclose(quat_to_matrix(demo.object_quat), written["target"][:, :3, :3], atol=1e-9)


def test_meshes_are_scaled_from_centimetres(taco):
    registry = AssetRegistry(taco_root=taco.root)
    np.testing.assert_allclose(registry.load(f"taco:{TOOL_ID}").visual.extents, np.array(TOOL_SIZE_CM) / 100)
    np.testing.assert_allclose(registry.load(f"taco:{TARGET_ID}").visual.extents,
                               np.array(TARGET_SIZE_CM) / 100)


def test_hands_match_mano_and_are_consistent(taco, demos):
    for seq, demo in demos.items():
        written = taco.written[seq]
        for side in ("left", "right"):
            joints = getattr(demo, f"{side}_keypoints21")
            expected = ManoHand(side, taco.mano_dir).joints21(
                written[f"{side}_pose"], written[f"{side}_trans"], written[f"{side}_betas"])
            np.testing.assert_allclose(joints, expected, atol=1e-6)
            # hand_trans is the wrist, in metres
            np.testing.assert_allclose(getattr(demo, f"{side}_wrist_pos"), written[f"{side}_trans"], atol=1e-9)
            np.testing.assert_allclose(getattr(demo, f"{side}_fingertips"), joints[:, [4, 8, 12, 16]])
            np.testing.assert_allclose(getattr(demo, f"{side}_wrist_quat"),
                                       hand_frame_from_mano_joints(joints, side))
            span = np.linalg.norm(joints[:, 12] - joints[:, 0], axis=-1)
            assert ((span > 0.1) & (span < 0.3)).all()  # a hand's length in metres


def test_folder_of_frames_equals_single_file(taco, broken_copy):
    hand_dir = broken_copy / "Hand_Poses" / TRIPLET / taco.sequences[1]
    written = taco.written[taco.sequences[1]]
    single = read_taco_sequence(broken_copy, TRIPLET, taco.sequences[1], taco.mano_dir)
    shutil.rmtree(hand_dir / "left_hand")
    write_hand(hand_dir, "left", written["left_pose"], written["left_trans"], per_frame_files=False)
    merged = read_taco_sequence(broken_copy, TRIPLET, taco.sequences[1], taco.mano_dir)
    np.testing.assert_allclose(single.left_keypoints21, merged.left_keypoints21)


def test_read_taco_reports_broken_sequences_and_goes_on(taco, broken_copy):
    def new_sequence(name):
        for kind in ("Hand_Poses", "Object_Poses"):
            shutil.copytree(broken_copy / kind / TRIPLET / taco.sequences[0], broken_copy / kind / TRIPLET / name)
        return broken_copy / "Hand_Poses" / TRIPLET / name, broken_copy / "Object_Poses" / TRIPLET / name

    hands, _ = new_sequence("20240101_001")
    (hands / "right_hand.pkl").unlink()
    hands, _ = new_sequence("20240101_002")
    frames = pickle.loads((hands / "left_hand.pkl").read_bytes())
    frames["00003"]["hand_pose"] = torch.zeros(47)
    (hands / "left_hand.pkl").write_bytes(pickle.dumps(frames))
    _, objects = new_sequence("20240101_003")
    np.save(objects / f"target_{TARGET_ID}.npy", np.tile(np.eye(4), (NUM_FRAMES - 1, 1, 1)))
    hands, _ = new_sequence("20240101_004")
    frames = pickle.loads((hands / "right_hand.pkl").read_bytes())
    (hands / "right_hand.pkl").write_bytes(pickle.dumps({k: frames[k] for k in list(frames)[:-2]}))
    _, objects = new_sequence("20240101_005")
    np.save(objects / f"tool_{TOOL_ID}.npy", np.tile(np.eye(4) * 100, (NUM_FRAMES, 1, 1)))

    demos, errors = read_taco(broken_copy, mano_dir=taco.mano_dir)
    assert [demo.name.split("/")[1] for demo in demos] == list(taco.sequences)
    problems = {Path(e.path).parent.name: (Path(e.path).name, e.field, e.problem) for e in errors}
    assert len(errors) == 5
    assert problems["20240101_001"][:2] == ("right_hand.pkl", "<file>")
    assert "does not exist" in problems["20240101_001"][2]
    assert problems["20240101_002"][:2] == ("left_hand.pkl", "frame '00003': hand_pose")
    assert "(47,)" in problems["20240101_002"][2]
    assert problems["20240101_003"][:2] == (f"target_{TARGET_ID}.npy", "pose")
    assert "7 frames" in problems["20240101_003"][2]
    assert problems["20240101_004"][:2] == ("right_hand.pkl", "hand_pose")
    assert "6 frames" in problems["20240101_004"][2]
    assert problems["20240101_005"][:2] == (f"tool_{TOOL_ID}.npy", "pose")


def test_unsafe_hand_pickle_is_reported_not_run(taco, broken_copy):
    marker = broken_copy / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    hands = broken_copy / "Hand_Poses" / TRIPLET / taco.sequences[0]
    (hands / "right_hand_shape.pkl").write_bytes(pickle.dumps({"hand_shape": Evil()}))
    demos, errors = read_taco(broken_copy, mano_dir=taco.mano_dir)
    assert len(demos) == 1 and len(errors) == 1
    assert errors[0].path.endswith("right_hand_shape.pkl") and "system" in errors[0].problem
    assert not marker.exists()


def test_missing_mano_model_explains_the_licence(taco, tmp_path, monkeypatch):
    monkeypatch.delenv(MANO_MODEL_ENV, raising=False)
    with pytest.raises(ManoModelMissingError, match="licen") as error:
        read_taco(taco.root, mano_dir=tmp_path)
    assert "--mano-dir" in str(error.value) and MANO_MODEL_ENV in str(error.value)
    with pytest.raises(ManoModelMissingError):
        read_taco_sequence(taco.root, TRIPLET, taco.sequences[0])


def test_mano_dir_from_environment(taco, monkeypatch):
    monkeypatch.setenv(MANO_MODEL_ENV, str(taco.mano_dir))
    demo = read_taco_sequence(taco.root, TRIPLET, taco.sequences[0])
    assert demo.num_frames == NUM_FRAMES


def test_not_a_taco_root(tmp_path):
    with pytest.raises(DemonstrationError, match="Hand_Poses"):
        list_taco_sequences(tmp_path)
