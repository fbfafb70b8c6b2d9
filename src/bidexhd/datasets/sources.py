"""One entry point for every demonstration source, used by the CLI and the pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.demonstrations.folder import load_folder
from bidexhd.demonstrations.format import Demonstration
from bidexhd.errors import DemonstrationError

SOURCES = ("benchmark", "procedural", "taco", "folder")


@dataclass(kw_only=True)
class SourceOptions:
    benchmark: str = "grab_default"
    """Benchmark definition name (bidexhd/benchmarks/<name>.json) or path, for source 'benchmark'."""
    folder: str | None = None
    """Folder of demonstration .npz files, for source 'folder'."""
    taco_root: str | None = None
    """TACO V1 root (with Hand_Poses/, Object_Poses/, Object_Models/), for source 'taco'."""
    mano_dir: str | None = None
    """Folder with the user's MANO_RIGHT.pkl / MANO_LEFT.pkl, for source 'taco'."""
    actions: list[str] = field(default_factory=list)
    """Restrict TACO to these actions (empty: all)."""
    per_triplet: int = 3
    """Procedural demonstrations per sub-task triplet."""
    seed: int = 0
    """Seed of the procedural generator."""


def load_source(source: str, options: SourceOptions, registry: AssetRegistry,
                show_progress: bool = True) -> tuple[str, list[Demonstration], list[str]]:
    """(task-set name, demonstrations, one message per demonstration that could not be used)."""
    if source == "benchmark":
        from bidexhd.datasets.benchmark import build_demonstrations, load_benchmark

        definition = load_benchmark(options.benchmark)
        demos, failures = build_demonstrations(definition, registry, show_progress)
        return definition.name, demos, failures
    if source == "procedural":
        from bidexhd.datasets.procedural import generate_suite

        return f"procedural-seed{options.seed}", generate_suite(options.per_triplet, options.seed), []
    if source == "taco":
        from bidexhd.datasets.taco import read_taco

        if not options.taco_root:
            raise ValueError("source 'taco' needs --taco-root (the TACO V1 folder)")
        demos, errors = read_taco(options.taco_root, options.actions or None, options.mano_dir)
        return "taco", demos, [str(e) for e in errors]
    if source == "folder":
        if not options.folder:
            raise ValueError("source 'folder' needs --folder DIR")
        report = load_folder(options.folder, registry)
        if not report.demonstrations:
            problem = (f"all {len(report.errors)} demonstration(s) rejected; first: {report.errors[0]}"
                       if report.errors else "no demonstration .npz files")
            raise DemonstrationError(options.folder, "--folder", problem)
        return Path(options.folder).name, report.demonstrations, [str(e) for e in report.errors]
    raise ValueError(f"unknown source '{source}' (choose from {', '.join(SOURCES)})")
