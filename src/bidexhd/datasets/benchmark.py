"""Benchmark definitions: which clip pairs form which semantic sub-task group.

A definition is a small JSON file shipped in `bidexhd/benchmarks/` (the default is
`grab_default.json`). Building it turns every listed pair into a bimanual Demonstration, cached on
disk by the definition's content; a pair that cannot be built is reported, never silently dropped.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.datasets import grab, grab_pairs
from bidexhd.datasets.grab_quality import clip_quality
from bidexhd.demonstrations.format import (
    Demonstration,
    DemonstrationError,
    load_demonstration,
    save_demonstration,
)
from bidexhd.utils.cache import cache_dir, digest
from bidexhd.utils.progress import progress

DEFAULT_BENCHMARK = "grab_default"
BUILD_VERSION = 1  # bump when pairing code changes what it writes


@dataclass(frozen=True)
class GroupDefinition:
    action: str
    tool: str
    object: str
    pairs: tuple[tuple[str, str], ...]

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.action, self.tool, self.object)


@dataclass(frozen=True)
class BenchmarkDefinition:
    name: str
    source: str
    groups: tuple[GroupDefinition, ...]
    classes: dict[str, list[str]] = field(default_factory=dict)
    path: str = ""

    @property
    def num_tasks(self) -> int:
        return sum(len(g.pairs) for g in self.groups)


class BenchmarkError(ValueError):
    pass


def available_benchmarks() -> list[str]:
    return sorted(p.name.removesuffix(".json") for p in resources.files("bidexhd.benchmarks").iterdir()
                  if p.name.endswith(".json"))


def load_benchmark(name_or_path: str = DEFAULT_BENCHMARK) -> BenchmarkDefinition:
    path = Path(name_or_path)
    if not path.is_file():
        path = Path(str(resources.files("bidexhd.benchmarks").joinpath(f"{name_or_path}.json")))
    if not path.is_file():
        raise BenchmarkError(f"unknown benchmark '{name_or_path}' (available: {available_benchmarks()})")
    raw = json.loads(path.read_text())
    classes = raw.get("classes", {})
    groups = []
    for index, group in enumerate(raw["groups"]):
        pairs = tuple((str(r), str(l)) for r, l in group["pairs"])
        definition = GroupDefinition(group["action"], group["tool"], group["object"], pairs)
        for right, left in pairs:
            _check_pair(path, index, definition, right, left, classes)
        groups.append(definition)
    return BenchmarkDefinition(raw["name"], raw["source"], tuple(groups), classes, str(path))


def _check_pair(path: Path, index: int, group: GroupDefinition, right: str, left: str,
                classes: dict[str, list[str]]) -> None:
    where = f"{path}: groups[{index}] pair ({right}, {left})"
    tool_object, verb = grab.split_clip_name(right)
    if verb != group.action:
        raise BenchmarkError(f"{where}: tool clip verb '{verb}' is not the group action '{group.action}'")
    for role, clip, wanted in (("tool", tool_object, group.tool), ("object", grab.split_clip_name(left)[0],
                                                                     group.object)):
        if clip != wanted and clip not in classes.get(wanted, []):
            raise BenchmarkError(f"{where}: {role} '{clip}' is not in class '{wanted}'")


def build_demonstrations(definition: BenchmarkDefinition, registry: AssetRegistry,
                         show_progress: bool = True) -> tuple[list[Demonstration], list[str]]:
    """Every pair as a Demonstration (cached), plus one message per pair that failed."""
    folder = cache_dir("benchmarks", f"{definition.name}-{digest(definition.groups, BUILD_VERSION)}")
    demos, failures = [], []
    jobs = [(g, order, pair) for g in definition.groups for order, pair in enumerate(g.pairs)]
    for group, order, (right, left) in progress(jobs, "pairing clips", show_progress):
        path = folder / f"{right}+{left}.npz"
        try:
            if path.is_file():
                demo = load_demonstration(path, registry)
            else:
                _require_quality(registry, right, left)
                demo, _ = grab_pairs.pair_clips(grab.load_clip(right), grab.load_clip(left), registry)
                demo.meta.update(group=list(group.key), group_order=order, benchmark=definition.name)
                save_demonstration(demo, path, registry)
            demos.append(demo)
        except (grab.GrabClipError, grab_pairs.PairingError, DemonstrationError) as error:
            failures.append(f"{group.key} {right}+{left}: {error}")
    return demos, failures


def _require_quality(registry: AssetRegistry, *clips: str) -> None:
    for clip in clips:
        quality = clip_quality(grab.load_clip(clip), registry)
        if not quality.passed:
            raise grab.GrabClipError(f"clip '{clip}' fails the quality filter: {quality.reason()}")

