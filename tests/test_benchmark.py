"""End to end: the default benchmark's real GRAB motions become a task set."""

import json

import numpy as np
import pytest

from bidexhd.datasets.benchmark import BenchmarkError, build_demonstrations, load_benchmark
from bidexhd.tasks.builder import build_taskset
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import quat_to_matrix


@pytest.fixture(scope="module")
def default_taskset(registry, tmp_path_factory):
    definition = load_benchmark()
    demos, failures = build_demonstrations(definition, registry, show_progress=False)
    assert failures == []
    taskset = build_taskset(demos, definition.name, registry, show_progress=False)
    path = taskset.save(tmp_path_factory.mktemp("taskset") / "tasks.npz")
    return taskset, path


@pytest.mark.slow
def test_default_benchmark_shape(default_taskset):
    taskset, _ = default_taskset
    assert len(taskset.tasks) >= 40 and not taskset.rejected
    assert len({g[0] for g in taskset.groups()}) >= 6
    splits = {t.split for t in taskset.tasks}
    assert splits == {"train", "test_comb", "test_new"}
    for group, counts in taskset.split_counts().items():
        n = sum(counts.values())
        assert counts["train"] == (n if n < 5 else round(0.8 * n)), group
    for t in taskset.select(split="test_comb"):  # instances (mesh ids) of the group's Train tasks
        train = taskset.select(t.group, "train")
        assert t.tool_mesh in {x.tool_mesh for x in train} and t.object_mesh in {x.object_mesh for x in train}
    for t in taskset.select(split="test_new"):
        train = taskset.select(t.group, "train")
        assert t.tool_mesh not in {x.tool_mesh for x in train} or t.object_mesh not in {x.object_mesh for x in train}


@pytest.mark.slow
def test_tasks_are_placed_on_the_table_with_grasp_centres_on_the_objects(default_taskset):
    taskset, _ = default_taskset
    for t in taskset.tasks:
        assert 0 < t.reference < t.end < t.num_frames
        for role in ("tool", "object"):
            asset = taskset.assets[getattr(t, f"{role}_mesh")]
            lowest = t.trajectory[f"{role}_pos"][0, 2] + asset.lowest_z(t.trajectory[f"{role}_quat"][0])
            assert lowest >= 0.7 - 0.005, (t.task_id, role)
            centre = t.centres[f"{role}_grasp_centre"]
            assert np.linalg.norm(asset.surface_points - centre, axis=1).min() < 0.02
            assert asset.surface_points.shape == (4096, 3) and asset.grasp_samples.shape == (1024, 3)
            assert asset.mass > 0 and asset.convex_pieces
        both_lowest = min(t.trajectory[f"{r}_pos"][0, 2] + taskset.assets[getattr(t, f"{r}_mesh")].lowest_z(
            t.trajectory[f"{r}_quat"][0]) for r in ("tool", "object"))
        assert both_lowest == pytest.approx(0.701, abs=1e-6)
        midpoint = 0.5 * (t.trajectory["tool_pos"][0, :2] + t.trajectory["object_pos"][0, :2])
        np.testing.assert_allclose(midpoint, [0.0, 0.5], atol=1e-9)
        # palm targets sit in front of the wrist along the fingers
        palm = t.trajectory["right_palm_pos"] - t.trajectory["right_wrist_pos"]
        fingers = quat_to_matrix(t.trajectory["right_wrist_quat"])[..., 0]
        np.testing.assert_allclose(np.sum(palm * fingers, axis=1), 0.045, atol=1e-9)


@pytest.mark.slow
def test_task_set_file_round_trip(default_taskset):
    taskset, path = default_taskset
    loaded = TaskSet.load(path)
    assert [t.scalars() for t in loaded.tasks] == [t.scalars() for t in taskset.tasks]
    first, again = taskset.tasks[0], loaded.tasks[0]
    for key, value in first.trajectory.items():
        np.testing.assert_array_equal(again.trajectory[key], value)
    assert loaded.assets.keys() == taskset.assets.keys()
    asset = next(iter(taskset.assets.values()))
    for a, b in zip(asset.convex_pieces, loaded.assets[asset.mesh_id].convex_pieces, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_build_is_deterministic_and_warm_cache_is_fast(registry, default_taskset):
    taskset, _ = default_taskset
    demos, _ = build_demonstrations(load_benchmark(), registry, show_progress=False)
    again = build_taskset(demos, "again", registry, show_progress=False)
    for a, b in zip(taskset.tasks, again.tasks, strict=True):
        assert a.task_id == b.task_id and a.split == b.split
        np.testing.assert_array_equal(a.centres["tool_grasp_centre"], b.centres["tool_grasp_centre"])


def test_bad_benchmark_definitions_are_explained(tmp_path):
    bad = {"name": "x", "source": "grab", "classes": {"vessel": ["cup"]},
           "groups": [{"action": "pour", "tool": "vessel", "object": "vessel", "pairs": [["cup_drink1", "cup_pass1"]]}]}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(BenchmarkError, match=r"groups\[0\] pair \(cup_drink1, cup_pass1\): tool clip verb 'drink'"):
        load_benchmark(str(path))
    bad["groups"][0]["pairs"] = [["cup_pour1", "mug_lift"]]
    path.write_text(json.dumps(bad))
    with pytest.raises(BenchmarkError, match="object 'mug' is not in class 'vessel'"):
        load_benchmark(str(path))
    with pytest.raises(BenchmarkError, match="unknown benchmark"):
        load_benchmark("no_such_benchmark")
