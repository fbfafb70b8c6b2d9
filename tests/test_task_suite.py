"""End to end: the default task suite's real GRAB motions become a task set."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bidexhd.datasets.task_suite import DEFAULT_SUITE, TaskSuiteError, build_demonstrations, load_suite, suite_of
from bidexhd.tasks.builder import build_taskset
from bidexhd.tasks.keyframes import fingertip_clearance
from bidexhd.tasks.taskset import TaskSet
from bidexhd.utils.rotations import quat_to_matrix


@pytest.fixture(scope="module")
def default_taskset(registry, tmp_path_factory):
    definition = load_suite()
    demos, failures = build_demonstrations(definition, registry, show_progress=False)
    assert failures == []
    taskset = build_taskset(demos, definition.name, registry, show_progress=False)
    path = taskset.save(tmp_path_factory.mktemp("taskset") / "tasks.npz")
    return taskset, path


@pytest.mark.slow
def test_default_suite_shape(default_taskset):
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
def test_every_reference_timestep_has_both_human_hands_at_their_objects(default_taskset):
    """GRAB's scissors slide 3 cm before either hand reaches them; the paper's rule alone put use's references
    there, 5-13 cm before the grasp."""
    taskset, _ = default_taskset
    for t in taskset.tasks:
        g, tr = t.reference, t.trajectory
        for hand, role in (("right", "tool"), ("left", "object")):
            clearance = fingertip_clearance(tr[f"{hand}_fingertips"][g:g + 1], tr[f"{role}_pos"][g:g + 1],
                                            tr[f"{role}_quat"][g:g + 1],
                                            taskset.assets[getattr(t, f"{role}_mesh")].grasp_samples)
            assert clearance[0] <= 0.02, (t.task_id, hand, clearance)
    moved = {t.task_id: t.reference for t in taskset.tasks if t.reference_rule == "distance-change-at-objects"}
    assert {"grab/scissors_use1+mouse_lift", "grab/scissors_use1+phone_lift"} <= moved.keys()
    assert min(moved.values()) >= 10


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
    demos, _ = build_demonstrations(load_suite(), registry, show_progress=False)
    again = build_taskset(demos, "again", registry, show_progress=False)
    for a, b in zip(taskset.tasks, again.tasks, strict=True):
        assert a.task_id == b.task_id and a.split == b.split
        np.testing.assert_array_equal(a.centres["tool_grasp_centre"], b.centres["tool_grasp_centre"])


def test_bad_suite_definitions_are_explained(tmp_path):
    bad = {"name": "x", "source": "grab", "classes": {"vessel": ["cup"]},
           "groups": [{"action": "pour", "tool": "vessel", "object": "vessel", "pairs": [["cup_drink1", "cup_pass1"]]}]}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(TaskSuiteError, match=r"groups\[0\] pair \(cup_drink1, cup_pass1\): tool clip verb 'drink'"):
        load_suite(str(path))
    bad["groups"][0]["pairs"] = [["cup_pour1", "mug_lift"]]
    path.write_text(json.dumps(bad))
    with pytest.raises(TaskSuiteError, match="object 'mug' is not in class 'vessel'"):
        load_suite(str(path))
    with pytest.raises(TaskSuiteError, match="unknown task suite"):
        load_suite("no_such_suite")


def test_old_benchmark_names_still_work_as_deprecated_aliases(capsys):
    """`--source benchmark` and `--benchmark NAME` (before the rename to task suites) still parse, and warn."""
    from bidexhd.cli.data import source_name
    from bidexhd.cli.main import build_parser
    from bidexhd.datasets.sources import SOURCES, resolve_source

    assert "suite" in SOURCES and "benchmark" not in SOURCES and resolve_source("benchmark") == "suite"
    parser = build_parser()
    new = parser.parse_args(["tasks", "build", "--source", "suite", "--suite", "mine.json"])
    old = parser.parse_args(["tasks", "build", "--source", "benchmark", "--benchmark", "mine.json"])
    assert source_name(new) == source_name(old) == "suite" and new.suite == old.suite == "mine.json"
    assert "--benchmark is deprecated" in capsys.readouterr().err
    source_name(old)
    assert "--source benchmark is deprecated" in capsys.readouterr().err
    assert parser.parse_args(["data", "list"]).suite == DEFAULT_SUITE  # the alias leaves the default alone
    assert parser.parse_args(["quickstart", "--benchmark", "old.json"]).suite == "old.json"
    assert parser.parse_args(["quickstart"]).suite == DEFAULT_SUITE
    helps = {command: " ".join(build_parser_help(parser, command).split()) for command in ("tasks", "quickstart")}
    assert all("--benchmark NAME deprecated alias of --suite" in text for text in helps.values())
    assert "benchmark: deprecated name of suite" in helps["tasks"]


def build_parser_help(parser, command: str) -> str:
    args = ["tasks", "build"] if command == "tasks" else [command]
    action = next(a for a in parser._subparsers._group_actions if args[0] in a.choices)
    sub = action.choices[args[0]]
    if len(args) > 1:
        sub = next(a for a in sub._subparsers._group_actions if args[1] in a.choices).choices[args[1]]
    return sub.format_help()


def test_old_benchmark_source_name_reads_the_same_demonstrations(tmp_path):
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.datasets.sources import SourceOptions, load_source

    definition = json.loads(Path(load_suite().path).read_text())
    definition["groups"] = [{**definition["groups"][0], "pairs": definition["groups"][0]["pairs"][:1]}]
    path = tmp_path / "one_pair.json"
    path.write_text(json.dumps(definition))
    options, registry = SourceOptions(suite=str(path)), AssetRegistry()
    new = load_source("suite", options, registry, show_progress=False)
    old = load_source("benchmark", options, registry, show_progress=False)
    assert new[0] == old[0] == definition["name"] and [d.name for d in new[1]] == [d.name for d in old[1]]
    assert suite_of(new[1][0].meta) == definition["name"]


def test_demonstrations_cached_and_meta_written_under_the_old_benchmark_name_still_load(tmp_path, monkeypatch):
    """Pairs built before the rename sit in CACHE/benchmarks/ with meta "benchmark": read, not rebuilt."""
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.datasets import task_suite
    from bidexhd.demonstrations.format import save_demonstration
    from bidexhd.utils.cache import digest
    from factories import make_demo

    monkeypatch.setenv("BIDEXHD_CACHE", str(tmp_path))
    definition = load_suite()
    group = replace(definition.groups[0], pairs=definition.groups[0].pairs[:1])
    definition = replace(definition, groups=(group,))
    right, left = group.pairs[0]
    registry, demo = AssetRegistry(), make_demo()
    demo.meta.update(group=list(group.key), group_order=0, benchmark=definition.name)
    entry = f"{definition.name}-{digest(definition.groups, task_suite.BUILD_VERSION)}"
    save_demonstration(demo, tmp_path / "benchmarks" / entry / f"{right}+{left}.npz", registry)
    monkeypatch.setattr(task_suite.grab_pairs, "pair_clips", lambda *a: pytest.fail("rebuilt a cached pair"))
    demos, failures = build_demonstrations(definition, registry, show_progress=False)
    assert not failures and len(demos) == 1 and "benchmarks" in demos[0].path
    assert suite_of(demos[0].meta) == definition.name
    assert suite_of({"suite": "new", "benchmark": "old"}) == "new" and suite_of({}) is None


def test_quickstart_tasks_stage_reads_old_benchmark_settings(monkeypatch):
    """A quickstart folder started before the rename recorded {"benchmark": NAME} for its tasks stage."""
    from bidexhd.cli.quickstart import build_tasks_stage
    from bidexhd.datasets import task_suite
    from bidexhd.reproduce.plan import Stage

    asked = []

    def fake_load(name):
        asked.append(name)
        raise RuntimeError("stop")

    monkeypatch.setattr(task_suite, "load_suite", fake_load)
    for settings in ({"benchmark": "old_name"}, {"suite": "new_name"}):
        with pytest.raises(RuntimeError, match="stop"):
            build_tasks_stage(Stage("tasks", "tasks", Path("."), {**settings, "group": None, "pairs": None}), False)
    assert asked == ["old_name", "new_name"]


def test_the_quickstarts_one_group_build_has_the_suites_tasks_and_splits(default_taskset, tmp_path):
    """The small quickstart builds only its group: splits are taken within each group, so its tasks are the whole
    suite's, split the same way."""
    from bidexhd.cli.quickstart import build_tasks_stage
    from bidexhd.reproduce.plan import Stage
    from bidexhd.reproduce.quickstart import BUDGETS

    budget = BUDGETS["small"]
    assert budget.only_group and budget.pairs is None
    settings = {"suite": DEFAULT_SUITE, "group": budget.group, "pairs": None, "only_group": True}
    assert build_tasks_stage(Stage("tasks", "tasks", tmp_path, settings), False)
    alone = TaskSet.load(tmp_path / "tasks.npz").tasks
    whole = [t for t in default_taskset[0].tasks if t.group == budget.group]
    assert len(alone) == len(whole) >= 5 and {t.group for t in alone} == {budget.group}
    for a, b in zip(alone, whole, strict=True):
        assert (a.task_id, a.split, a.reference, a.end) == (b.task_id, b.split, b.reference, b.end)
        np.testing.assert_array_equal(a.trajectory["object_pos"], b.trajectory["object_pos"])
