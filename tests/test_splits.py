import numpy as np

from bidexhd.tasks.config import TaskBuildConfig
from bidexhd.tasks.splits import assign_all_splits, assign_splits, reassign_splits, train_count
from bidexhd.tasks.taskset import EXCLUDED, Task, TaskSet


def task(tool, obj, i, triplet=None, valid=True):
    """A task whose tool and object instances (mesh ids) are `tool` and `obj`; the triplet names the
    categories only, as TACO and procedural triplets do."""
    return Task(task_id=f"t{i}", triplet=triplet or ("pour", "vessel", "vessel"), group=("pour", "vessel", "vessel"),
                split="", source="x", sequence=f"s{i}", fps=30.0, tool_mesh=tool, object_mesh=obj, reference=0,
                end=10, reference_rule="", offset=np.zeros(3), trajectory={}, centres={}, valid=valid)


def test_train_counts_follow_the_80_20_rule():
    config = TaskBuildConfig()
    assert [train_count(n, config) for n in (1, 4, 5, 6, 8, 9, 10, 34)] == [1, 4, 4, 5, 6, 7, 8, 27]


def test_comb_versus_new():
    tasks = [task("cup", "mug", 0), task("teapot", "mug", 1), task("cup", "bowl", 2), task("teapot", "bowl", 3),
             task("cup", "plate", 4), task("teapot", "plate", 5), task("teapot", "cup", 6), task("jug", "mug", 7),
             task("cup", "mug", 8), task("cup", "mug", 9)]
    assign_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks] == ["train"] * 8 + ["test_comb", "test_comb"]
    tasks = [*tasks[:7], tasks[8], tasks[7], tasks[9]]  # the new tool now falls into the test part
    assign_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks[8:]] == ["test_new", "test_comb"]


def test_instances_not_category_names_decide_comb_versus_new():
    # TACO-like: every task of the group is (dust, brush, pan); the instances are the mesh ids.
    triplet = ("dust", "brush", "pan")
    tasks = [task(f"taco:00{i % 2}", f"taco:10{i % 2}", i, triplet) for i in range(8)]
    tasks += [task("taco:009", "taco:100", 8, triplet),   # a brush no Train task holds
              task("taco:000", "taco:109", 9, triplet),   # a pan no Train task holds
              task("taco:001", "taco:100", 10, triplet)]  # both instances seen (in different Train tasks)
    assign_splits(tasks[:10], TaskBuildConfig())
    assert [t.split for t in tasks[:10]] == ["train"] * 8 + ["test_new", "test_new"]
    assign_splits([*tasks[:8], tasks[10]], TaskBuildConfig(min_group_size_for_test=5, train_fraction=0.89))
    assert tasks[10].split == "test_comb"


def test_a_tool_seen_only_as_an_object_is_new():
    tasks = [task("bowl_a", "bowl_b", i) for i in range(4)] + [task("bowl_b", "bowl_b", 4)]
    assign_splits(tasks, TaskBuildConfig(min_group_size_for_test=5))
    assert tasks[4].split == "test_new"


def test_splits_are_over_valid_tasks_only():
    # t3 is the only Train task with the tool "jug"; once it is invalid, the test task with "jug" is new,
    # and the group (5 valid tasks) trains on its first 4 valid ones.
    tasks = [task("cup", "mug", 0), task("cup", "mug", 1), task("cup", "mug", 2), task("jug", "mug", 3),
             task("cup", "mug", 4), task("jug", "mug", 5)]
    assign_all_splits(tasks, TaskBuildConfig())
    assert [t.split for t in tasks] == ["train"] * 5 + ["test_comb"]
    tasks[3].valid = False
    taskset = TaskSet("t", tasks, {}, TaskBuildConfig().to_dict())
    changes = reassign_splits(taskset)
    assert [t.split for t in tasks] == ["train"] * 3 + [EXCLUDED, "train", "test_new"]
    assert changes == {"t3": ("train", EXCLUDED), "t5": ("test_comb", "test_new")}
    assert [t.task_id for t in taskset.select(split="train", valid_only=False)] == ["t0", "t1", "t2", "t4"]
    tasks[3].valid = True  # a later validation that passes it puts it back
    assert reassign_splits(taskset) == {"t3": (EXCLUDED, "train"), "t5": ("test_new", "test_comb")}


def test_reassign_uses_the_build_config_of_the_task_set():
    tasks = [task("cup", "mug", i) for i in range(4)]
    config = TaskBuildConfig(min_group_size_for_test=4, train_fraction=0.5, groups=[("pour", "vessel", "vessel")])
    assert TaskBuildConfig.from_dict(config.to_dict()) == config
    reassign_splits(TaskSet("t", tasks, {}, config.to_dict()))
    assert [t.split for t in tasks] == ["train", "train", "test_comb", "test_comb"]
    reassign_splits(TaskSet("t", tasks, {}, {}))  # no config stored: the defaults
    assert [t.split for t in tasks] == ["train"] * 4


def test_taco_brush_instance_in_no_train_task_makes_test_new(tmp_path):
    from bidexhd.assets.registry import AssetRegistry
    from bidexhd.datasets.taco import read_taco
    from bidexhd.tasks.builder import build_taskset
    from taco_fixture import make_taco_group

    # 10 sequences of (dust, brush, pan): the first 8 (in sequence order) train with brushes 001/002 and
    # pans 101/102; the test part is a new brush 003 with a seen pan, and a seen brush with a seen pan.
    sequences = {f"20231105_{i:03d}": (f"00{1 + i % 2}", f"10{1 + i // 4 % 2}") for i in range(8)}
    sequences |= {"20231105_008": ("003", "101"), "20231105_009": ("002", "101")}
    fixture = make_taco_group(tmp_path, "(dust, brush, pan)", sequences)
    demos, errors = read_taco(fixture.root, mano_dir=fixture.mano_dir)
    assert not errors and len(demos) == 10
    taskset = build_taskset(demos, "taco", AssetRegistry(taco_root=fixture.root), show_progress=False)
    assert not taskset.rejected, taskset.rejected
    splits = {t.sequence.split("/")[1]: (t.split, t.tool_mesh) for t in taskset.tasks}
    assert all(t.triplet == ("dust", "brush", "pan") for t in taskset.tasks)
    assert [splits[s][0] for s in sorted(splits)[:8]] == ["train"] * 8
    assert splits["20231105_008"] == ("test_new", "taco:003")
    assert splits["20231105_009"] == ("test_comb", "taco:002")
