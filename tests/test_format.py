import json

import numpy as np
import pytest

from bidexhd.demonstrations import (
    ARRAY_KEYS,
    DemonstrationError,
    load_demonstration,
    load_folder,
    save_demonstration,
)
from factories import make_demo


def write_raw(path, demo, **changes):
    """Write a demonstration file bypassing validation, with fields replaced or (value None) removed."""
    arrays = {key: value for key, value in demo.arrays().items()}
    meta = dict(demo.meta)
    for key, value in changes.items():
        if key.startswith("meta."):
            meta.pop(key[5:]) if value is None else meta.__setitem__(key[5:], value)
        elif value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    return path


def test_round_trip(tmp_path, demo):
    path = save_demonstration(demo, tmp_path / "demo.npz")
    loaded = load_demonstration(path)
    assert loaded.meta == demo.meta
    for key in ARRAY_KEYS:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(demo, key))
    assert loaded.num_frames == 60 and loaded.triplet == ("pour", "cubesmall", "cup")


@pytest.mark.parametrize(
    ("changes", "field", "message"),
    [
        ({"tool_pos": None}, "tool_pos", "missing"),
        ({"meta.fps": None}, "meta.fps", "missing"),
        ({"left_fingertips": np.zeros((60, 5, 3))}, "left_fingertips", "shape (60, 5, 3) is not (N, 4, 3)"),
        ({"object_pos": np.zeros((59, 3))}, "object_pos", "has 59 frames"),
        ({"meta.mirrored": True}, "meta.mirrored", "must map"),
        ({"meta.fps": -3}, "meta.fps", "must be positive"),
    ],
)
def test_bad_fields_are_named(tmp_path, demo, changes, field, message):
    path = write_raw(tmp_path / "bad.npz", demo, **changes)
    with pytest.raises(DemonstrationError) as info:
        load_demonstration(path)
    assert info.value.field == field
    assert message in str(info.value)
    assert str(path) in str(info.value)


def test_nan_is_reported_with_its_frame(tmp_path, demo):
    wrist = demo.right_wrist_pos.copy()
    wrist[17, 1] = np.nan
    with pytest.raises(DemonstrationError, match=r"non-finite value .* at frame 17") as info:
        load_demonstration(write_raw(tmp_path / "nan.npz", demo, right_wrist_pos=wrist))
    assert info.value.field == "right_wrist_pos"


def test_non_unit_quaternion(tmp_path, demo):
    quat = demo.tool_quat.copy()
    quat[5] *= 1.01
    with pytest.raises(DemonstrationError, match=r"frame 5 has norm 1\.0100") as info:
        load_demonstration(write_raw(tmp_path / "quat.npz", demo, tool_quat=quat))
    assert info.value.field == "tool_quat"
    quat[5] = demo.tool_quat[5] * 1.0005  # inside the 1e-3 tolerance
    load_demonstration(write_raw(tmp_path / "ok.npz", demo, tool_quat=quat))


def test_missing_mesh(tmp_path, demo):
    path = write_raw(tmp_path / "mesh.npz", demo, **{"meta.object_mesh": "grab:no_such_object"})
    with pytest.raises(DemonstrationError, match="mesh 'grab:no_such_object' cannot be resolved") as info:
        load_demonstration(path)
    assert info.value.field == "meta.object_mesh"
    assert load_demonstration(path, check_meshes=False).meta["object_mesh"] == "grab:no_such_object"


def test_corrupt_file_and_bad_json(tmp_path, demo):
    (tmp_path / "garbage.npz").write_bytes(b"not a zip")
    with pytest.raises(DemonstrationError, match=r"not a NumPy \.npz archive"):
        load_demonstration(tmp_path / "garbage.npz")
    np.savez(tmp_path / "json.npz", meta=np.array("{broken"), **demo.arrays())
    with pytest.raises(DemonstrationError, match="not valid JSON") as info:
        load_demonstration(tmp_path / "json.npz")
    assert info.value.field == "meta"


def test_object_arrays_are_refused_without_unpickling(tmp_path, demo):
    arrays = demo.arrays()
    arrays["tool_pos"] = np.array([object()] * 60, dtype=object)
    np.savez(tmp_path / "pickled.npz", meta=np.array(json.dumps(demo.meta)), **arrays)
    with pytest.raises(DemonstrationError, match=r"object \(pickled\) array"):
        load_demonstration(tmp_path / "pickled.npz")


def test_folder_reports_broken_files_and_keeps_the_rest(tmp_path):
    for seed in range(3):
        save_demonstration(make_demo(seed=seed), tmp_path / f"good{seed}.npz")
    write_raw(tmp_path / "bad.npz", make_demo(), object_quat=None)
    report = load_folder(tmp_path)
    assert [d.name for d in report.demonstrations] == ["synthetic_0", "synthetic_1", "synthetic_2"]
    assert len(report.errors) == 1 and report.errors[0].field == "object_quat"
    assert "3 demonstrations loaded, 1 skipped" in report.summary()
    assert "bad.npz" in report.summary()


def test_save_refuses_invalid_data(tmp_path, demo):
    demo.tool_pos[3] = np.inf
    with pytest.raises(DemonstrationError):
        save_demonstration(demo, tmp_path / "x.npz")
    assert not list(tmp_path.iterdir())
