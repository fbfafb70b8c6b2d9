"""What a report holds, independent of its format: text, tables, figures and rollouts (Markdown and HTML render it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Table:
    key: str
    """Anchor / file stem, e.g. "table1"."""
    title: str
    caption: str
    """What every cell averages."""
    headers: list[str]
    rows: list[list[str]]


@dataclass(frozen=True)
class Image:
    path: Path
    """The file, inside the report folder (PNG or GIF)."""
    caption: str


@dataclass(frozen=True)
class Video:
    path: Path
    """The file, inside the report folder (MP4; a GIF is shown as an image)."""
    poster: Path
    """A PNG still: shown before playing, and instead of the video where video is not supported."""
    caption: str


@dataclass
class Section:
    title: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    images: list[Image] = field(default_factory=list)
    videos: list[Video] = field(default_factory=list)


@dataclass
class Document:
    title: str
    root: Path
    """The report folder; image paths are written relative to it."""
    sections: list[Section] = field(default_factory=list)

    @property
    def tables(self) -> list[Table]:
        return [t for s in self.sections for t in s.tables]

    @property
    def images(self) -> list[Image]:
        return [i for s in self.sections for i in s.images]

    @property
    def videos(self) -> list[Video]:
        return [v for s in self.sections for v in s.videos]
