"""One progress-bar helper so every long loop looks the same (tqdm on stderr)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], description: str, enabled: bool = True) -> Iterator[T]:
    items = list(items)
    yield from tqdm(items, desc=description, disable=not enabled or len(items) < 2, leave=False,
                    dynamic_ncols=True)
