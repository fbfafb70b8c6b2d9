"""`KEY=VALUE` overrides as the command line and config files write them."""

from __future__ import annotations

import json
from typing import Any


def parse_override(text: str) -> tuple[str, Any]:
    """'reward.gate=or' -> ('reward.gate', 'or'); values are JSON where they parse ('true', '200', '0.1')."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ValueError(f"env override '{text}' is not KEY=VALUE")
    try:
        return key.strip(), json.loads(raw)
    except json.JSONDecodeError:
        return key.strip(), raw


def parse_overrides(texts: list[str]) -> dict[str, Any]:
    """Repeated `--env KEY=VALUE` flags as one mapping (the last of a repeated key wins)."""
    return dict(parse_override(text) for text in texts)
