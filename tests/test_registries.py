"""Every registered entry at the extension points runs: demonstration sources, mesh resolvers, policy kinds.

A new entry without a case here fails `test_every_*_has_a_case`, so it cannot be added untested.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import trimesh

from bidexhd.algorithms.policy_kinds import POLICY_KINDS, evaluate_checkpoint, policy_kind
from bidexhd.algorithms.rollout_policy import checkpoint_policy
from bidexhd.assets.procedural_meshes import procedural_names
from bidexhd.assets.registry import MESH_RESOLVERS, AssetRegistry, parse_mesh_id
from bidexhd.datasets.sources import SOURCES, SourceOptions, load_source
from bidexhd.datasets.task_suite import load_suite
from bidexhd.demonstrations.format import save_demonstration
from bidexhd.errors import CheckpointError
from bidexhd.sim.env import BimanualEnv
from bidexhd.tasks.taskset import TaskSet
from factories import make_demo
from taco_fixture import TOOL_ID, make_taco_root


def one_pair_suite(folder: Path) -> str:
    """The default task suite cut to its first group's first pair, as a definition file."""
    definition = json.loads(Path(load_suite().path).read_text())
    definition["groups"] = [{**definition["groups"][0], "pairs": definition["groups"][0]["pairs"][:1]}]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "one_pair.json"
    path.write_text(json.dumps(definition))
    return str(path)


def source_case(name: str, folder: Path) -> tuple[SourceOptions, AssetRegistry]:
    if name == "suite":
        return SourceOptions(suite=one_pair_suite(folder)), AssetRegistry()
    if name == "procedural":
        return SourceOptions(per_triplet=1, seed=3), AssetRegistry()
    if name == "taco":
        taco = make_taco_root(folder / "taco")
        return SourceOptions(taco_root=str(taco.root), mano_dir=str(taco.mano_dir)), AssetRegistry(taco.root)
    if name == "folder":
        registry = AssetRegistry()
        for seed in range(2):
            save_demonstration(make_demo(seed=seed), folder / "demos" / f"demo{seed}.npz", registry)
        return SourceOptions(folder=str(folder / "demos")), registry
    raise KeyError(name)


def test_every_source_has_a_case(tmp_path):
    for name in SOURCES:
        source_case(name, tmp_path / name)  # KeyError for a source added without a case


@pytest.mark.parametrize("name", list(SOURCES))
def test_every_demonstration_source_reads_demonstrations_whose_meshes_resolve(name, tmp_path):
    if name == "taco":
        pytest.importorskip("smplx")
    options, registry = source_case(name, tmp_path)
    set_name, demos, skipped = load_source(name, options, registry, show_progress=False)
    assert set_name and demos and not skipped
    prefix = SOURCES[name].mesh_prefix
    for demo in demos[:3]:
        for mesh_id in (demo.meta["tool_mesh"], demo.meta["object_mesh"]):
            assert prefix is None or parse_mesh_id(mesh_id)[0] == prefix, mesh_id
            assert registry.load(mesh_id).visual.faces.shape[0] > 0
    assert set(SOURCES[name].options) <= set(SourceOptions.__dataclass_fields__)


def mesh_case(prefix: str, folder: Path) -> tuple[str, AssetRegistry]:
    if prefix == "grab":
        return "grab:cubesmall", AssetRegistry()
    if prefix == "procedural":
        return f"procedural:{procedural_names()[0]}", AssetRegistry()
    if prefix == "taco":
        taco = make_taco_root(folder / "taco")
        return f"taco:{TOOL_ID}", AssetRegistry(taco.root)
    if prefix == "file":
        path = folder / "box.stl"
        trimesh.creation.box((0.1, 0.05, 0.02)).export(path)
        return f"file:{path}", AssetRegistry()
    raise KeyError(prefix)


@pytest.mark.parametrize("prefix", list(MESH_RESOLVERS))
def test_every_mesh_resolver_loads_and_mirrors(prefix, tmp_path):
    mesh_id, registry = mesh_case(prefix, tmp_path)
    assert registry.can_resolve(mesh_id) and not registry.can_resolve(mesh_id + "_no_such")
    mesh, mirrored = registry.load(mesh_id), registry.load(mesh_id + "@mirrored")
    assert mesh.visual.extents.max() < 1.0  # metres
    assert mirrored.visual.vertices[:, 0].tolist() == pytest.approx((-mesh.visual.vertices[:, 0]).tolist())


def trained_run(kind: str) -> str:
    """A one-iteration run of the kind, from the trainers' own test configs."""
    if kind == "teacher":
        from test_dagger import teacher_run

        return teacher_run()
    if kind == "student":
        from bidexhd.algorithms.train_student import train_student
        from test_dagger import student_config

        run = Path(teacher_dir()) / "student"
        train_student(student_config(iterations=1), run, show_progress=False)
        return str(run)
    if kind == "bc":
        from bidexhd.algorithms.train_bc import train_bc
        from test_bc import bc_config

        run = Path(teacher_dir()) / "bc"
        train_bc(bc_config(iterations=1, rollouts=0), run, show_progress=False)
        return str(run)
    raise KeyError(kind)


def teacher_dir() -> str:
    from test_dagger import teacher_run

    return str(Path(teacher_run()).parent)


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(POLICY_KINDS))
def test_every_policy_kind_evaluates_and_steps_its_rollout_policy(kind):
    run = trained_run(kind)
    evaluation = evaluate_checkpoint(run, episodes=1, nthread=1)
    assert evaluation["policy"] == kind and evaluation["splits"]["train"]["num_tasks"] > 0
    policy = checkpoint_policy(run)
    assert policy.kind == kind
    env = BimanualEnv(TaskSet.load(policy.taskset), 2, nthread=1, config=policy.env_config)
    try:
        act = policy.make(env)
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, *_ = env.step(act(obs))
        assert all(torch.isfinite(o).all() for o in obs.values())
    finally:
        env.close()


def test_an_unknown_policy_kind_names_the_field():
    with pytest.raises(CheckpointError, match=r"field 'policy'.*unknown policy kind 'robot'"):
        policy_kind({"policy": "robot"}, "run/iter_1.pt")
