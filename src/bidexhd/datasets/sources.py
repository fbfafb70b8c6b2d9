"""One entry point for every demonstration source, used by the CLI and the pipeline."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.demonstrations.folder import load_folder
from bidexhd.demonstrations.format import Demonstration
from bidexhd.errors import DemonstrationError


@dataclass(kw_only=True)
class SourceOptions:
    suite: str = "grab_default"
    """Task-suite name (bidexhd/suites/<name>.json) or definition path, for source 'suite'."""
    folder: str | None = None
    """Folder of demonstration .npz files, for source 'folder'."""
    taco_root: str | None = None
    """TACO V1 root (with Hand_Poses/, Object_Poses/, Object_Models/), for source 'taco'."""
    mano_dir: str | None = None
    """Folder with the user's MANO_RIGHT.pkl / MANO_LEFT.pkl, for source 'taco' (None: $BIDEXHD_MANO_DIR)."""
    actions: tuple[str, ...] = ()
    """Restrict TACO to these actions (empty: all)."""
    per_triplet: int = 3
    """Procedural demonstrations per sub-task triplet."""
    seed: int = 0
    """Seed of the procedural generator; `tasks build` also samples the task set with it (TaskBuildConfig.seed)."""


Reader = Callable[[SourceOptions, AssetRegistry, bool], tuple[str, list[Demonstration], list[str]]]


@dataclass(frozen=True)
class DemonstrationSource:
    """One place where demonstrations come from: a new source is one entry in SOURCES."""

    name: str
    """`--source` value."""
    help: str
    """One line for `--help`."""
    options: tuple[str, ...]
    """The SourceOptions fields it reads (the CLI says which flags belong to which source)."""
    read: Reader
    """(options, asset registry, show progress) -> (task-set name, demonstrations, one message per skipped one)."""
    mesh_prefix: str | None
    """The resolver of its demonstrations' mesh ids (`assets.registry.MESH_RESOLVERS`), e.g. "taco" for
    "taco:013"; None where the files name their own (any resolver)."""


def _read_suite(options: SourceOptions, registry: AssetRegistry, show_progress: bool):
    from bidexhd.datasets.task_suite import build_demonstrations, load_suite

    definition = load_suite(options.suite)
    demos, failures = build_demonstrations(definition, registry, show_progress)
    return definition.name, demos, failures


def _read_procedural(options: SourceOptions, registry: AssetRegistry, show_progress: bool):
    from bidexhd.datasets.procedural import generate_suite

    return f"procedural-seed{options.seed}", generate_suite(options.per_triplet, options.seed), []


def _read_taco(options: SourceOptions, registry: AssetRegistry, show_progress: bool):
    from bidexhd.datasets.taco import read_taco

    if not options.taco_root:
        raise ValueError("source 'taco' needs --taco-root (the TACO V1 folder)")
    demos, errors = read_taco(options.taco_root, options.actions or None, options.mano_dir)
    return "taco", demos, [str(e) for e in errors]


def _read_folder(options: SourceOptions, registry: AssetRegistry, show_progress: bool):
    if not options.folder:
        raise ValueError("source 'folder' needs --folder DIR")
    report = load_folder(options.folder, registry)
    if not report.demonstrations:
        problem = (f"all {len(report.errors)} demonstration(s) rejected; first: {report.errors[0]}"
                   if report.errors else "no demonstration .npz files")
        raise DemonstrationError(options.folder, "--folder", problem)
    return Path(options.folder).name, report.demonstrations, [str(e) for e in report.errors]


SOURCES: dict[str, DemonstrationSource] = {source.name: source for source in (
    DemonstrationSource("suite", "GRAB clips paired by a task-suite definition", ("suite",), _read_suite, "grab"),
    DemonstrationSource("procedural", "generated motions on procedural meshes", ("per_triplet", "seed"),
                        _read_procedural, "procedural"),
    DemonstrationSource("taco", "TACO V1 recordings (your MANO model)", ("taco_root", "mano_dir", "actions"),
                        _read_taco, "taco"),
    DemonstrationSource("folder", "demonstration .npz files in a folder (`bidexhd data export`)", ("folder",),
                        _read_folder, None),
)}


SOURCE_ALIASES: dict[str, str] = {"benchmark": "suite"}
"""Deprecated source names still accepted: old name -> the source it now is."""


def resolve_source(source: str) -> str:
    """The registered name of `source`, an alias replaced by its source (unknown names are returned as given)."""
    return SOURCE_ALIASES.get(source, source)


def load_source(source: str, options: SourceOptions, registry: AssetRegistry,
                show_progress: bool = True) -> tuple[str, list[Demonstration], list[str]]:
    """(task-set name, demonstrations, one message per demonstration that could not be used)."""
    source = resolve_source(source)
    if source not in SOURCES:
        raise ValueError(f"unknown source '{source}' (choose from {', '.join(SOURCES)})")
    return SOURCES[source].read(options, registry, show_progress)
