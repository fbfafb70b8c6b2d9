"""Unpickle third-party data files (MANO models, TACO hand poses) without running arbitrary code.

A pickle can call any importable function while it loads, so the unpickler below resolves only
the globals needed to rebuild containers, numpy arrays, scipy sparse matrices, torch tensors and
the chumpy arrays of the Python-2 era MANO files. chumpy itself is never imported: its objects
become `_ChumpyStandIn`s, which `safe_load` turns into plain numpy arrays.
"""

from __future__ import annotations

import collections
import copyreg
import importlib
import io
import pickle
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

# Python-2 pickles name these modules differently; the base class renames them, overrides don't.
_PY2_MODULES = {"__builtin__": "builtins", "copy_reg": "copyreg"}
# `object` only ever reaches copyreg._reconstructor as the base class of a new-style instance.
_BUILTINS = {"dict", "list", "tuple", "set", "frozenset", "bytearray", "complex", "slice", "object"}
_TORCH_STORAGES = {f"{kind}Storage" for kind in ("Float", "Double", "Half", "BFloat16", "Long", "Int",
                                                 "Short", "Char", "Byte", "Bool")}
_SPARSE_CLASSES = {f"{fmt}_{kind}" for fmt in ("csc", "csr", "coo") for kind in ("matrix", "array")}


class UnsafePickleError(pickle.UnpicklingError):
    """The pickle refers to a global outside the allow-list; nothing of it was executed."""


class _ChumpyStandIn:
    """Takes the place of any chumpy class; chumpy keeps the array value in state['x']."""

    def __init__(self, *args: Any, **kwargs: Any):
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state


def _load_torch_bytes(data: bytes) -> Any:
    """Replacement for torch.storage._load_from_bytes, which would call torch.load unrestricted."""
    import torch

    return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")


def _numpy_core(submodule: str) -> Any:
    try:  # numpy 2; there numpy.core is a deprecated alias, so old pickles' names are mapped here
        return importlib.import_module(f"numpy._core.{submodule}")
    except ImportError:  # numpy 1
        return importlib.import_module(f"numpy.core.{submodule}")


def _numpy_global(module: str, name: str) -> Any:
    if module == "numpy" and name in {"ndarray", "dtype"}:
        return getattr(np, name)
    if module in {"numpy.core.multiarray", "numpy._core.multiarray"} and name in {"_reconstruct", "scalar"}:
        return getattr(_numpy_core("multiarray"), name)
    if module in {"numpy.core.numeric", "numpy._core.numeric"} and name == "_frombuffer":
        return _numpy_core("numeric")._frombuffer
    return None


def _torch_global(module: str, name: str) -> Any:
    if module == "torch.storage" and name == "_load_from_bytes":
        return _load_torch_bytes
    if module == "torch._utils" and name in {"_rebuild_tensor_v2", "_rebuild_tensor", "_rebuild_parameter"}:
        import torch._utils

        return getattr(torch._utils, name)
    if module == "torch" and name in _TORCH_STORAGES:
        import torch

        return getattr(torch, name)
    return None


def _allowed_global(module: str, name: str) -> Any:
    """The object for an allowed global, or None."""
    if module == "builtins" and name in _BUILTINS:
        return getattr(__import__("builtins"), name)
    if (module, name) == ("collections", "OrderedDict"):
        return collections.OrderedDict
    # Safe because the class and base it receives pass through find_class too.
    if (module, name) == ("copyreg", "_reconstructor"):
        return copyreg._reconstructor
    # Protocol-2 pickles written by Python 3 store bytes as _codecs.encode(str, 'latin1').
    if (module, name) == ("_codecs", "encode"):
        import codecs

        return codecs.encode
    if module.startswith("numpy"):
        return _numpy_global(module, name)
    if module.startswith("scipy.sparse") and name in _SPARSE_CLASSES:
        import scipy.sparse

        return getattr(scipy.sparse, name)  # old module paths (scipy.sparse.csc) are deprecated
    if module.startswith("torch"):
        return _torch_global(module, name)
    if module == "chumpy" or module.startswith("chumpy."):
        return _ChumpyStandIn
    return None


class SafeUnpickler(pickle.Unpickler):
    def __init__(self, file: BinaryIO, path: str, encoding: str = "latin1"):
        super().__init__(file, encoding=encoding)
        self.path = path

    def find_class(self, module: str, name: str) -> Any:
        found = _allowed_global(_PY2_MODULES.get(module, module), name)
        if found is None:
            raise UnsafePickleError(
                f"{self.path}: pickle tries to load '{module}.{name}', which is not allowed"
            )
        return found


def _replace_stand_ins(obj: Any, path: str) -> Any:
    if isinstance(obj, _ChumpyStandIn):
        state = obj.state
        if not isinstance(state, dict) or "x" not in state:
            raise pickle.UnpicklingError(f"{path}: a chumpy object without an array value 'x' "
                                         "(only plain chumpy.Ch arrays are supported)")
        return np.asarray(_replace_stand_ins(state["x"], path))
    if isinstance(obj, dict):
        for key, value in obj.items():
            obj[key] = _replace_stand_ins(value, path)
        return obj
    if isinstance(obj, list):
        return [_replace_stand_ins(value, path) for value in obj]
    if isinstance(obj, tuple):
        return tuple(_replace_stand_ins(value, path) for value in obj)
    return obj


def safe_load(path_or_file: str | Path | BinaryIO, encoding: str = "latin1") -> Any:
    """Unpickle with the allow-list; chumpy arrays come back as numpy arrays.

    Raises UnsafePickleError (before anything disallowed runs) for any other global.
    """
    if isinstance(path_or_file, str | Path):
        path = str(path_or_file)
        with open(path_or_file, "rb") as file:
            obj = SafeUnpickler(file, path, encoding).load()
    else:
        path = str(getattr(path_or_file, "name", "<stream>"))
        obj = SafeUnpickler(path_or_file, path, encoding).load()
    return _replace_stand_ins(obj, path)
