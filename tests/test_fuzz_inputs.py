"""A fuzzer for the files users hand to bidexhd (issue 15, item 6): demonstrations, task sets, checkpoints and
metrics.csv files are corrupted at random (truncation, byte flips, NUL padding, wrong dtypes and shapes, NaN and
inf, missing and extra keys) and read by the loaders the CLI uses. Each must end in a one-line error naming the
file, or in the one documented recovery: the corruption touched no data (a flipped zip timestamp, an extra
array), and what loads equals the original. No other file of the folder may change."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bidexhd.algorithms.checkpoint import load_checkpoint, restore_modules, save_checkpoint
from bidexhd.algorithms.teacher_config import TeacherConfig
from bidexhd.cli.main import main
from bidexhd.demonstrations.format import load_demonstration, save_demonstration
from bidexhd.errors import InputError
from bidexhd.report.runs import ReportInputError, read_metrics
from bidexhd.tasks.taskset import TaskSet
from factories import make_demo, suite_taskset_file

FUZZ = settings(max_examples=50, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# --- corruptions --------------------------------------------------------------------------------------------

@st.composite
def byte_damage(draw) -> Callable[[bytes], bytes]:
    """Truncation, a flipped bit, NUL padding over the tail, or garbage spliced in."""
    kind = draw(st.sampled_from(["truncate", "flip", "nul_tail", "splice"]))
    where, bit = draw(st.floats(0, 1, exclude_max=True)), draw(st.integers(0, 7))

    def damage(data: bytes) -> bytes:
        i = int(where * len(data))
        if kind == "truncate":
            return data[:i]
        if kind == "flip":
            return data[:i] + bytes([data[i] ^ (1 << bit)]) + data[i + 1:]
        if kind == "nul_tail":
            return data[:i] + b"\0" * (len(data) - i)
        return data[:i] + b"garbage\n\xff" + data[i:]

    return damage


@st.composite
def array_damage(draw, keys: list[str]) -> Callable[[dict[str, np.ndarray]], None]:
    """Change one array of an .npz in place: drop it, add an extra one, wrong dtype or shape, NaN or inf."""
    kind = draw(st.sampled_from(["drop", "extra", "int", "text", "float32", "cut_column", "add_axis", "scalar",
                                 "nan", "inf"]))
    key, where = draw(st.sampled_from(keys)), draw(st.floats(0, 1, exclude_max=True))

    def damage(arrays: dict[str, np.ndarray]) -> None:
        value = arrays[key]
        if kind == "drop":
            del arrays[key]
        elif kind == "extra":
            arrays["unexpected.array"] = np.zeros(3)
        elif kind == "int":
            arrays[key] = value.astype(np.int64) if np.issubdtype(value.dtype, np.number) else np.ones(3, int)
        elif kind == "text":
            arrays[key] = value.astype(str)
        elif kind == "float32" and np.issubdtype(value.dtype, np.number):
            arrays[key] = value.astype(np.float32)
        elif kind == "cut_column":
            arrays[key] = value[..., :-1] if value.ndim else value
        elif kind == "add_axis":
            arrays[key] = value[None]
        elif kind == "scalar":
            arrays[key] = np.array(1.0)
        elif value.size and np.issubdtype(value.dtype, np.floating):
            flat = value.copy().reshape(-1)
            flat[int(where * flat.size)] = np.nan if kind == "nan" else np.inf
            arrays[key] = flat.reshape(value.shape)

    return damage


@st.composite
def json_damage(draw) -> Callable[[object], object]:
    """Drop a key, add one, or give a value the wrong type, somewhere in a JSON document."""
    kind = draw(st.sampled_from(["drop", "extra", "wrong_type"]))
    path_choice = draw(st.lists(st.floats(0, 1, exclude_max=True), min_size=1, max_size=4))
    wrong = draw(st.sampled_from([None, True, -1, 1e300, "text", [], {}]))

    def damage(document: object) -> object:
        node = document
        for choice in path_choice[:-1]:  # walk down to a container
            children = list(node.values()) if isinstance(node, dict) else node if isinstance(node, list) else []
            containers = [c for c in children if isinstance(c, dict | list) and c]
            if not containers:
                break
            node = containers[int(choice * len(containers))]
        keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        if not keys:
            return document
        key = keys[int(path_choice[-1] * len(keys))]
        if kind == "drop" and isinstance(node, dict):
            del node[key]
        elif kind == "extra" and isinstance(node, dict):
            node["unexpected_key"] = wrong
        else:
            node[key] = wrong
        return document

    return damage


# --- the harness ---------------------------------------------------------------------------------------------

def digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def fuzz_folder(original: Path) -> Path:
    """A fresh folder holding a copy of `original` and a bystander file that nothing may touch."""
    folder = Path(tempfile.mkdtemp(prefix="bidexhd-fuzz-"))
    shutil.copy(original, folder / original.name)
    (folder / "bystander.txt").write_text("must stay as it is\n")
    return folder


def byte_damaged_copy(original: Path, damage: Callable[[bytes], bytes]) -> tuple[Path, Path]:
    """(fuzz folder, the damaged copy of `original` in it)."""
    folder = fuzz_folder(original)
    path = folder / original.name
    path.write_bytes(damage(original.read_bytes()))
    return folder, path


def npz_damaged_copy(original: Path, change: Callable[[dict[str, np.ndarray]], None]) -> tuple[Path, Path]:
    """(fuzz folder, a copy of the .npz `original` in it whose arrays `change` edited in place)."""
    folder = fuzz_folder(original)
    path = folder / original.name
    with np.load(original) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(path, **arrays)
    return folder, path


def damage_json_array(arrays: dict[str, np.ndarray], key: str, damage: Callable[[object], object]) -> None:
    arrays[key] = np.array(json.dumps(damage(json.loads(str(arrays[key])))))


def run_cli(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def assert_one_line_error(code: int, err: str, path: Path) -> None:
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("bidexhd: error: ") and str(path) in lines[0], err
    assert "(run with --debug" not in lines[0], f"not an input error: {err}"


def assert_loader_error(error: Exception, path: Path) -> None:
    assert isinstance(error, InputError | ReportInputError), repr(error)
    assert "\n" not in str(error) and str(path) in str(error), str(error)


# --- demonstrations ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def demo_file(tmp_path_factory) -> Path:
    return save_demonstration(make_demo(), tmp_path_factory.mktemp("demo") / "demo.npz")


def check_demonstration(folder: Path, path: Path, original: Path) -> None:
    before = digests(folder)
    code, err = run_cli(["data", "show", str(path)])
    if code == 0:  # recovery: nothing that matters changed
        loaded, reference = load_demonstration(path), load_demonstration(original)
        assert {k: loaded.meta[k] for k in reference.meta} == reference.meta  # extra meta keys are allowed
        for key, value in reference.arrays().items():
            np.testing.assert_allclose(loaded.arrays()[key], value, rtol=1e-6)
    else:
        assert_one_line_error(code, err, path)
    assert digests(folder) == before


DEMO_KEYS = ["tool_pos", "object_quat", "left_fingertips", "right_wrist_quat", "meta"]


@FUZZ
@given(damage=array_damage(DEMO_KEYS), meta_damage=st.none() | json_damage())
def test_fuzz_demonstration_arrays(demo_file, damage, meta_damage):
    change = damage if meta_damage is None else lambda arrays: damage_json_array(arrays, "meta", meta_damage)
    folder, path = npz_damaged_copy(demo_file, change)
    check_demonstration(folder, path, demo_file)


# --- task sets -----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def taskset_file() -> Path:
    return suite_taskset_file(("pour", "vessel", "vessel"), pairs=1)


def check_taskset(folder: Path, path: Path, original: Path) -> None:
    before = digests(folder)
    code, err = run_cli(["tasks", "list", str(path), "--json"])
    if code == 0:
        loaded, reference = TaskSet.load(path), TaskSet.load(original)
        assert [t.scalars() for t in loaded.tasks] == [t.scalars() for t in reference.tasks]
        for ours, theirs in zip(loaded.tasks, reference.tasks, strict=True):
            for key, value in theirs.trajectory.items():
                np.testing.assert_allclose(ours.trajectory[key], value, rtol=1e-6)
        assert sorted(loaded.assets) == sorted(reference.assets)
    else:
        assert_one_line_error(code, err, path)
    assert digests(folder) == before


@FUZZ
@given(data=st.data())
def test_fuzz_taskset_arrays_and_manifest(taskset_file, data):
    with np.load(taskset_file) as archive:
        keys = sorted(archive.files)
    if data.draw(st.booleans(), label="manifest"):
        damage = data.draw(json_damage(), label="json damage")
        folder, path = npz_damaged_copy(taskset_file, lambda arrays: damage_json_array(arrays, "manifest", damage))
    else:
        folder, path = npz_damaged_copy(taskset_file, data.draw(array_damage(keys), label="array damage"))
    check_taskset(folder, path, taskset_file)


# --- checkpoints ---------------------------------------------------------------------------------------------

def tiny_modules() -> dict[str, dict[str, torch.nn.Module]]:
    torch.manual_seed(0)
    return {"agent": {"policy": torch.nn.Linear(3, 2)}}


@pytest.fixture(scope="module")
def checkpoint_file(tmp_path_factory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "iter_0000001.pt", tiny_modules(),
                           config=TeacherConfig().to_dict(), iteration=1, env_steps=8)


def read_checkpoint_like_evaluate(path: Path) -> dict[str, dict[str, torch.nn.Module]]:
    """What `bidexhd evaluate --checkpoint` does before it builds an env: load, read the config, restore."""
    payload = load_checkpoint(path)
    TeacherConfig.from_dict(payload["config"])
    modules = {"agent": {"policy": torch.nn.Linear(3, 2)}}
    restore_modules(modules, payload["modules"])
    return modules


def check_checkpoint(folder: Path, path: Path, original: Path) -> None:
    before = digests(folder)
    try:
        restored = read_checkpoint_like_evaluate(path)
    except Exception as error:
        # restore_modules sees states, not the file: its errors name the checkpoint's field alone
        assert_loader_error(error, "checkpoint" if "modules." in str(error) else path)
    else:  # recovery: the bytes that changed carried no data
        for key, value in tiny_modules()["agent"]["policy"].state_dict().items():
            assert torch.equal(restored["agent"]["policy"].state_dict()[key], value)
    assert digests(folder) == before


@pytest.mark.parametrize(("fixture", "check"), [("demo_file", check_demonstration), ("taskset_file", check_taskset),
                                                 ("checkpoint_file", check_checkpoint)])
@settings(FUZZ, suppress_health_check=[*FUZZ.suppress_health_check, HealthCheck.function_scoped_fixture])
@given(damage=byte_damage())
def test_fuzz_file_bytes(request, fixture, check, damage):
    original = request.getfixturevalue(fixture)
    folder, path = byte_damaged_copy(original, damage)
    check(folder, path, original)


@FUZZ
@given(key=st.sampled_from(["format", "config", "iteration", "env_steps", "modules", "weight"]),
       kind=st.sampled_from(["drop", "wrong_type", "wrong_shape"]))
def test_fuzz_checkpoint_payload(checkpoint_file, key, kind):
    folder = fuzz_folder(checkpoint_file)
    path = folder / checkpoint_file.name
    payload = torch.load(checkpoint_file, weights_only=True)
    state = payload["modules"]["agent"]["policy"]
    if key == "weight" and kind == "drop":
        del state["weight"]
    elif key == "weight":
        state["weight"] = torch.zeros(5, 7) if kind == "wrong_shape" else torch.zeros(())
    elif kind == "drop":
        del payload[key]
    else:
        payload[key] = [1, 2] if kind == "wrong_type" else "x"
    torch.save(payload, path)
    check_checkpoint(folder, path, checkpoint_file)


# --- metrics.csv ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def metrics_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "metrics.csv"
    rows = ["iteration,env_steps,wall_s,episodes,r1@0.1,r2@0.1,mean_reward,env_fps,fps,blowups"]
    rows += [f"{i},{i * 512},{i * 0.7:.3f},{4 * i},,{0.01 * i:.2f},{0.5 + i:.3f},900,700,0" for i in range(1, 9)]
    path.write_text("\n".join(rows) + "\n")
    return path


@FUZZ
@given(damage=byte_damage())
def test_fuzz_metrics_csv(metrics_file, damage):
    """`bidexhd report` reads metrics.csv with read_metrics: a damaged file is a one-line error naming it, or it
    reads with every row before the damage intact (a torn line's missing cells are NaN)."""
    folder, path = byte_damaged_copy(metrics_file, damage)
    original, damaged = metrics_file.read_bytes(), path.read_bytes()
    first_change = next((i for i, (a, b) in enumerate(zip(original, damaged, strict=False)) if a != b), len(damaged))
    intact_rows = max(original[:first_change].count(b"\n") - 1, 0)  # whole data lines before the damage
    before = digests(folder)
    try:
        columns = read_metrics(path)
    except Exception as error:
        assert_loader_error(error, path)
    else:
        reference = read_metrics(metrics_file)
        assert {"iteration", "env_steps"} <= set(columns) and len(columns["iteration"]) <= 9
        for key, values in columns.items():  # every cell a number or NaN (an empty or torn cell)
            assert all(isinstance(v, float) for v in values), key
        # A text file has no checksum: a flipped digit changes its value unseen, but never the rows before it.
        if intact_rows:  # then the header is intact too
            head = {k: v[:intact_rows] for k, v in reference.items()}
            assert {k: v[:intact_rows] for k, v in columns.items()} == head
    assert digests(folder) == before
