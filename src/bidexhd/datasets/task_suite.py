"""Task-suite definitions: which clip pairs form which semantic sub-task group.

A definition is a small JSON file shipped in `bidexhd/suites/` (the default is `grab_default.json`). Building
it turns every listed pair into a bimanual Demonstration, cached on disk by the definition's content; a pair
that cannot be built is reported, never silently dropped. (Task suites were called "benchmarks" before; the
old cache folder and demonstration meta key are still read.)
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

DEFAULT_SUITE = "grab_default"
BUILD_VERSION = 1  # bump when pairing code changes what it writes
LEGACY_CACHE = "benchmarks"
"""The cache folder of paired demonstrations from when task suites were called benchmarks; still read."""
LEGACY_META_KEY = "benchmark"
"""The demonstration meta key that named the suite before the rename; still read (`suite_of`)."""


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
class TaskSuiteDefinition:
    name: str
    source: str
    groups: tuple[GroupDefinition, ...]
    classes: dict[str, list[str]] = field(default_factory=dict)
    path: str = ""

    @property
    def num_tasks(self) -> int:
        return sum(len(g.pairs) for g in self.groups)


class TaskSuiteError(ValueError):
    pass


def available_suites() -> list[str]:
    return sorted(p.name.removesuffix(".json") for p in resources.files("bidexhd.suites").iterdir()
                  if p.name.endswith(".json"))


def load_suite(name_or_path: str = DEFAULT_SUITE) -> TaskSuiteDefinition:
    path = Path(name_or_path)
    if not path.is_file():
        path = Path(str(resources.files("bidexhd.suites").joinpath(f"{name_or_path}.json")))
    if not path.is_file():
        raise TaskSuiteError(f"unknown task suite '{name_or_path}' (available: {available_suites()})")
    raw = json.loads(path.read_text())
    classes = raw.get("classes", {})
    groups = []
    for index, group in enumerate(raw["groups"]):
        pairs = tuple((str(r), str(l)) for r, l in group["pairs"])
        definition = GroupDefinition(group["action"], group["tool"], group["object"], pairs)
        for right, left in pairs:
            _check_pair(path, index, definition, right, left, classes)
        groups.append(definition)
    return TaskSuiteDefinition(raw["name"], raw["source"], tuple(groups), classes, str(path))


def _check_pair(path: Path, index: int, group: GroupDefinition, right: str, left: str,
                classes: dict[str, list[str]]) -> None:
    where = f"{path}: groups[{index}] pair ({right}, {left})"
    tool_object, verb = grab.split_clip_name(right)
    if verb != group.action:
        raise TaskSuiteError(f"{where}: tool clip verb '{verb}' is not the group action '{group.action}'")
    for role, clip, wanted in (("tool", tool_object, group.tool), ("object", grab.split_clip_name(left)[0],
                                                                     group.object)):
        if clip != wanted and clip not in classes.get(wanted, []):
            raise TaskSuiteError(f"{where}: {role} '{clip}' is not in class '{wanted}'")


def build_demonstrations(definition: TaskSuiteDefinition, registry: AssetRegistry,
                         show_progress: bool = True) -> tuple[list[Demonstration], list[str]]:
    """Every pair as a Demonstration (cached), plus one message per pair that failed."""
    entry = f"{definition.name}-{digest(definition.groups, BUILD_VERSION)}"
    folder, legacy = cache_dir("suites", entry), cache_dir() / LEGACY_CACHE / entry
    demos, failures = [], []
    jobs = [(g, order, pair) for g in definition.groups for order, pair in enumerate(g.pairs)]
    for group, order, (right, left) in progress(jobs, "pairing clips", show_progress):
        path = folder / f"{right}+{left}.npz"
        try:
            if path.is_file():
                demo = load_demonstration(path, registry)
            elif (legacy / path.name).is_file():  # built before the rename: same content, old meta key
                demo = load_demonstration(legacy / path.name, registry)
            else:
                _require_quality(registry, right, left)
                demo, _ = grab_pairs.pair_clips(grab.load_clip(right), grab.load_clip(left), registry)
                demo.meta.update(group=list(group.key), group_order=order, suite=definition.name)
                save_demonstration(demo, path, registry)
            demos.append(demo)
        except (grab.GrabClipError, grab_pairs.PairingError, DemonstrationError) as error:
            failures.append(f"{group.key} {right}+{left}: {error}")
    return demos, failures


def suite_of(meta: dict) -> str | None:
    """The task suite a demonstration was paired by: meta "suite", or the "benchmark" key older files carry."""
    name = meta.get("suite", meta.get(LEGACY_META_KEY))
    return None if name is None else str(name)


def _require_quality(registry: AssetRegistry, *clips: str) -> None:
    for clip in clips:
        quality = clip_quality(grab.load_clip(clip), registry)
        if not quality.passed:
            raise grab.GrabClipError(f"clip '{clip}' fails the quality filter: {quality.reason()}")

