import pickle
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bidexhd.datasets.mano import (
    MANO_MODEL_ENV,
    MANOPTH_ORDER,
    TIP_VERTICES,
    ManoHand,
    ManoModelMissingError,
    find_mano_model,
)
from bidexhd.utils.safe_pickle import UnsafePickleError, safe_load
from mano_fixture import random_mano_model, write_mano_pickle, write_random_mano_model


@pytest.fixture(scope="module")
def mano_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mano")
    write_random_mano_model(folder / "MANO_RIGHT.pkl", "right", seed=0)
    write_random_mano_model(folder / "MANO_LEFT.pkl", "left", seed=1)
    return folder


@pytest.fixture(scope="module")
def right(mano_dir):
    return ManoHand("right", mano_dir)


def _rest_joints21(side, seed):
    """Rest joints of the random model in manopth order, tips from the tip vertices."""
    model = random_mano_model(side, seed)
    tips = model["v_template"][list(TIP_VERTICES[side])]
    return np.concatenate([model["J"], tips])[list(MANOPTH_ORDER)]


def test_random_model_has_mano_keys_and_shapes(mano_dir):
    model = safe_load(mano_dir / "MANO_RIGHT.pkl")
    shapes = {key: np.shape(value) for key, value in model.items() if key not in ("bs_style", "bs_type")}
    assert shapes == {"v_template": (778, 3), "shapedirs": (778, 3, 10), "posedirs": (778, 3, 135),
                      "J_regressor": (16, 778), "J": (16, 3), "weights": (778, 16), "kintree_table": (2, 16),
                      "f": (1538, 3), "hands_components": (45, 45), "hands_mean": (45,)}
    assert type(model["shapedirs"]) is np.ndarray  # written as chumpy.ch.Ch, read back as numpy
    assert list(model["kintree_table"][0, 1:]) == [0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
    np.testing.assert_allclose(model["J_regressor"] @ model["v_template"], model["J"], atol=1e-12)


def test_find_model_in_dir_env_and_models_subfolder(mano_dir, tmp_path, monkeypatch):
    assert find_mano_model("left", mano_dir) == mano_dir / "MANO_LEFT.pkl"
    monkeypatch.setenv(MANO_MODEL_ENV, str(mano_dir))
    assert find_mano_model("right") == mano_dir / "MANO_RIGHT.pkl"
    nested = write_random_mano_model(tmp_path / "mano_v1_2" / "models" / "MANO_RIGHT.pkl")
    assert find_mano_model("right", tmp_path / "mano_v1_2") == nested
    with pytest.raises(ValueError, match="side"):
        find_mano_model("both", mano_dir)


@pytest.mark.parametrize("given", [False, True])
def test_missing_model_explains_the_licence(tmp_path, monkeypatch, given):
    monkeypatch.delenv(MANO_MODEL_ENV, raising=False)
    with pytest.raises(ManoModelMissingError) as error:
        find_mano_model("right", tmp_path if given else None)
    message = str(error.value)
    for phrase in ("MANO_RIGHT.pkl", "licence", "not be redistributed", "download", "--mano-dir",
                   MANO_MODEL_ENV):
        assert phrase in message
    assert isinstance(error.value, FileNotFoundError)


def test_rest_pose_joints_follow_manopth_order(right):
    trans = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]])
    joints = right.joints21(np.zeros((2, 48)), trans, np.zeros(10))
    rest = _rest_joints21("right", 0)
    assert joints.shape == (2, 21, 3)
    for frame in range(2):
        np.testing.assert_allclose(joints[frame], rest - rest[0] + trans[frame], atol=1e-9)
    # Fingers point along +x from the wrist; the thumb chain (1-4) is on the index side (+y).
    assert (joints[0, [4, 8, 12, 16, 20], 0] > 0.05).all()
    assert joints[0, 4, 1] > joints[0, 8, 1] > joints[0, 12, 1] > joints[0, 16, 1] > joints[0, 20, 1]


def test_posed_joints_are_finite_distinct_and_wrist_is_trans(right):
    rng = np.random.default_rng(3)
    pose, trans = rng.normal(0, 0.4, (5, 48)), rng.normal(0, 0.3, (5, 3))
    joints = right.joints21(pose, trans, rng.normal(0, 1, 10))
    assert np.isfinite(joints).all()
    np.testing.assert_allclose(joints[:, 0], trans, atol=1e-12)
    gaps = np.linalg.norm(joints[:, :, None] - joints[:, None], axis=-1) + np.eye(21)
    assert gaps.min() > 1e-3
    bone = np.linalg.norm(joints[:, 4] - joints[:, 3], axis=-1)  # thumb tip to its last joint
    assert (bone > 0.005).all() and (bone < 0.05).all()  # metres, not millimetres


def test_global_orientation_rotates_about_the_wrist(right):
    rotvec = np.array([0.3, -1.0, 0.5])
    pose = np.zeros((1, 48))
    flat = right.joints21(pose, np.zeros((1, 3)), np.zeros(10))[0]
    pose[0, :3] = rotvec
    turned = right.joints21(pose, np.zeros((1, 3)), np.zeros(10))[0]
    np.testing.assert_allclose(turned, flat @ Rotation.from_rotvec(rotvec).as_matrix().T, atol=1e-9)


def test_left_hand_takes_middle_tip_from_vertex_445(tmp_path):
    model = random_mano_model("left", seed=1)
    model["v_template"][445] += [0.01, 0.0, 0.0]
    write_mano_pickle(tmp_path / "MANO_LEFT.pkl", model)
    joints = ManoHand("left", tmp_path).joints21(np.zeros((1, 48)), np.zeros((1, 3)), np.zeros(10))[0]
    np.testing.assert_allclose(joints[12], model["v_template"][445] - model["J"][0], atol=1e-9)
    assert joints[13, 1] > joints[9, 1]  # mirrored: the ring finger lies on +y of the middle for a left hand


def test_bad_input_shapes_are_rejected(right):
    with pytest.raises(ValueError, match="hand_pose"):
        right.joints21(np.zeros((2, 45)), np.zeros((2, 3)), np.zeros(10))
    with pytest.raises(ValueError):
        right.joints21(np.zeros((2, 48)), np.zeros((3, 3)), np.zeros(10))


def test_model_file_is_read_with_the_safe_unpickler(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("ran",))

    (tmp_path / "MANO_RIGHT.pkl").write_bytes(pickle.dumps({"v_template": Evil()}))
    with pytest.raises(UnsafePickleError, match=r"builtins\.print"):
        ManoHand("right", tmp_path)


def test_missing_smplx_gives_install_hint(mano_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "smplx", None)
    with pytest.raises(ImportError, match=r"bidexhd\[taco\]"):
        ManoHand("right", mano_dir)
