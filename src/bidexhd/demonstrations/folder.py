"""Load every demonstration of a folder; broken files are reported, never silently dropped."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bidexhd.assets.registry import AssetRegistry
from bidexhd.demonstrations.format import Demonstration, DemonstrationError, load_demonstration


@dataclass
class FolderReport:
    """What a folder scan found: the usable demonstrations and one error per broken file."""

    demonstrations: list[Demonstration] = field(default_factory=list)
    errors: list[DemonstrationError] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"{len(self.demonstrations)} demonstrations loaded, {len(self.errors)} skipped"]
        lines += [f"  skipped {error}" for error in self.errors]
        return "\n".join(lines)


def load_folder(folder: str | Path, registry: AssetRegistry | None = None, check_meshes: bool = True,
                pattern: str = "*.npz") -> FolderReport:
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder of demonstrations")
    report = FolderReport()
    for path in sorted(folder.glob(pattern)):
        try:
            report.demonstrations.append(load_demonstration(path, registry, check_meshes))
        except DemonstrationError as error:
            report.errors.append(error)
    return report
