import builtins
import io
import os
import pickle
import sys
import warnings

import numpy as np
import pytest
import scipy.sparse
import torch

from bidexhd.utils.safe_pickle import UnsafePickleError, safe_load


class _RunsCommand:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Calls:
    def __init__(self, function, *args):
        self.function, self.args = function, args

    def __reduce__(self):
        return (self.function, self.args)


def test_os_system_is_refused_and_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"hand_pose": _RunsCommand(marker)}))
    with pytest.raises(UnsafePickleError, match=r"evil\.pkl: pickle tries to load '\w+\.system', which is"):
        safe_load(path)
    assert not marker.exists()


@pytest.mark.parametrize("function", [builtins.eval, builtins.getattr, builtins.__import__, os.remove])
def test_other_callables_are_refused(function):
    with pytest.raises(UnsafePickleError):
        safe_load(io.BytesIO(pickle.dumps(_Calls(function, "x"))))


def test_python2_builtin_names_are_checked_too():
    data = b"c__builtin__\neval\n(S'1+1'\ntR."
    with pytest.raises(UnsafePickleError, match=r"__builtin__\.eval"):
        safe_load(io.BytesIO(data))


def test_torch_bytes_are_loaded_weights_only(tmp_path):
    # The nested torch payload is itself a pickle: it must not get an unrestricted torch.load.
    marker = tmp_path / "pwned"
    nested = _Calls(torch.storage._load_from_bytes, pickle.dumps(_RunsCommand(marker), protocol=2))
    with pytest.raises(pickle.UnpicklingError, match="Weights only load failed"):
        safe_load(io.BytesIO(pickle.dumps(nested)))
    assert not marker.exists()


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_torch_tensors_load(protocol):
    data = {"00001": {"hand_pose": torch.arange(48, dtype=torch.float32),
                      "hand_trans": torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64, requires_grad=True)},
            "param": torch.nn.Parameter(torch.ones(2))}
    out = safe_load(io.BytesIO(pickle.dumps(data, protocol=protocol)))
    assert torch.equal(out["00001"]["hand_pose"], torch.arange(48, dtype=torch.float32))
    assert out["00001"]["hand_trans"].dtype == torch.float64
    assert out["00001"]["hand_trans"].requires_grad
    assert torch.equal(out["param"].detach(), torch.ones(2))


@pytest.mark.parametrize("protocol", [0, 2, 5])
def test_numpy_arrays_and_scalars_load(tmp_path, protocol):
    data = {"a": np.arange(12.0).reshape(3, 4), "view": np.arange(10)[::3], "i": np.int64(7),
            "f": np.float32(0.5), "strings": np.array(["ab", "c"]), "nested": [(1, 2), {3}, 4j]}
    path = tmp_path / "arrays.pkl"
    path.write_bytes(pickle.dumps(data, protocol=protocol))
    out = safe_load(path)
    np.testing.assert_array_equal(out["a"], data["a"])
    np.testing.assert_array_equal(out["view"], [0, 3, 6, 9])
    assert out["i"] == 7 and out["f"] == np.float32(0.5) and list(out["strings"]) == ["ab", "c"]
    assert out["nested"] == [(1, 2), {3}, 4j]


def test_old_module_paths_load_without_deprecated_imports():
    # Files written by numpy 1 / old scipy (MANO's J_regressor) name numpy.core and scipy.sparse.csc.
    data = pickle.dumps({"a": np.eye(2), "J": scipy.sparse.csc_matrix(np.eye(3))}, protocol=2)
    data = data.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
    data = data.replace(b"scipy.sparse._csc", b"scipy.sparse.csc")
    assert b"scipy.sparse.csc\n" in data
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = safe_load(io.BytesIO(data))
    np.testing.assert_array_equal(out["a"], np.eye(2))
    assert scipy.sparse.issparse(out["J"])
    np.testing.assert_array_equal(out["J"].toarray(), np.eye(3))


def _chumpy_bytes(state: dict, old_style: bool = False) -> bytes:
    """A pickled chumpy.ch.Ch as Python 2 wrote it (NEWOBJ, or copy_reg._reconstructor for old protocols)."""
    body = pickle.dumps(state, protocol=2)[2:-1]  # the state dict, without PROTO and STOP
    if old_style:
        head = b"ccopy_reg\n_reconstructor\n(cchumpy.ch\nCh\nc__builtin__\nobject\nNtR"
    else:
        head = b"cchumpy.ch\nCh\n)\x81"
    return head + body + b"b"


@pytest.mark.parametrize("old_style", [False, True])
def test_chumpy_arrays_become_numpy(old_style):
    had_chumpy = "chumpy" in sys.modules
    shapedirs = np.random.default_rng(0).normal(size=(5, 3, 2))
    ch = _chumpy_bytes({"x": shapedirs, "_dirty_vars": set()}, old_style)
    # {"shapedirs": Ch, "parts": [Ch]}
    data = b"\x80\x02}X\t\x00\x00\x00shapedirs" + ch + b"sX\x05\x00\x00\x00parts]" + ch + b"as."
    out = safe_load(io.BytesIO(data))
    assert type(out["shapedirs"]) is np.ndarray and type(out["parts"][0]) is np.ndarray
    np.testing.assert_array_equal(out["shapedirs"], shapedirs)
    np.testing.assert_array_equal(out["parts"][0], shapedirs)
    assert ("chumpy" in sys.modules) == had_chumpy


def test_chumpy_object_without_value_is_reported():
    select = _chumpy_bytes({"a": 1}).replace(b"chumpy.ch\nCh", b"chumpy.reordering\nSelect")
    data = b"\x80\x02" + select + b"."
    with pytest.raises(pickle.UnpicklingError, match="chumpy"):
        safe_load(io.BytesIO(data))
