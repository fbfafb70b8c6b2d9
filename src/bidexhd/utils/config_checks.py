"""Range checks of config fields, run in the configs' `__post_init__`: a bad count fails where the config is
built, with the field's name, not as an IndexError deep inside a run."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from bidexhd.errors import ArgumentError


def _value(config: Any, name: str) -> Any:
    return getattr(config, name)


def require_count(owner: str, name: str, value: Any, minimum: int = 1, optional: bool = False) -> None:
    """`value` (the field `name` of `owner`) is an int >= minimum (or None where `optional`)."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise ArgumentError(owner, name, f"must be a whole number, got {value!r}")
    if value < minimum:
        raise ArgumentError(owner, name, f"must be at least {minimum}, got {value}")


def check_count(config: Any, name: str, minimum: int = 1, optional: bool = False) -> None:
    """`config.name` is an int >= minimum (or None where `optional`)."""
    require_count(type(config).__name__, name, _value(config, name), minimum, optional)


def check_counts(config: Any, names: tuple[str, ...], minimum: int = 1, optional: bool = False) -> None:
    for name in names:
        check_count(config, name, minimum, optional)


def check_number(config: Any, name: str, *, minimum: float | None = None, above: float | None = None,
                 maximum: float | None = None, optional: bool = False) -> None:
    """`config.name` is a finite real number in range: >= minimum, > above, <= maximum (or None where
    `optional`)."""
    value = _value(config, name)
    if value is None and optional:
        return
    owner = type(config).__name__
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ArgumentError(owner, name, f"must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise ArgumentError(owner, name, f"must be at least {minimum:g}, got {value:g}")
    if above is not None and value <= above:
        raise ArgumentError(owner, name, f"must be greater than {above:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise ArgumentError(owner, name, f"must be at most {maximum:g}, got {value:g}")


def check_sizes(config: Any, name: str) -> None:
    """`config.name` is a non-empty sequence of positive layer widths."""
    sizes = _value(config, name)
    if not sizes or any(isinstance(s, bool) or not isinstance(s, int) or s < 1 for s in sizes):
        raise ArgumentError(type(config).__name__, name, f"must be positive layer widths, got {sizes!r}")


def config_from_mapping(cls: type, values: Mapping[str, Any], where: str | None = None) -> Any:
    """`cls(**values)`, refusing a key that is not one of its fields by name (a dropped key would silently run
    another experiment than the one written down); `where` names the file or stage the values came from."""
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ArgumentError(where or cls.__name__, unknown[0], f"is not a field of {cls.__name__}")
    return cls(**values)
