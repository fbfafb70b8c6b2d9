"""Command-line flags generated from a config dataclass, so that its fields are the only place defaults and help live.

Each field becomes one flag: its default is the field's, its help the docstring written under the field. Types map
to argparse: bool → `--x/--no-x`, Literal → choices, tuple[T, ...] → several values, `X | None` → also accepts
"none". A `FlagSpec` renames a flag or gives it its own parser (`--net paper`, `--group "(pour, vessel, vessel)"`).
`given_fields` says which flags the user typed, for the options a resumed run may change.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

GIVEN = "_given_fields"
"""Namespace attribute: the set of field names whose flag was on the command line."""


@dataclass(frozen=True)
class FlagSpec:
    """How one field's flag differs from the generated one."""

    flag: str | None = None
    """Flag name, e.g. "--net" for hidden_sizes (None: --field-name)."""
    parse: Callable[[str], Any] | None = None
    """Parser of one command-line value (None: from the field's type)."""
    repeat: bool = False
    """The flag may be given several times; the values are collected in a tuple (a dict for dict fields)."""
    choices: Sequence[Any] | None = None
    """Allowed values where the type does not say them (Literal fields get theirs from the type)."""
    required: bool = False
    """The command needs the flag although the field has a default."""
    metavar: str | None = None
    """Placeholder shown in the usage line."""


class DeferredFlagsParser(argparse.ArgumentParser):
    """A parser whose flags are added when it is first used (parsing, usage, help). Config flags need their
    config's module, which imports torch and MuJoCo; importing every command's would slow every `bidexhd` call."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._deferred: list[Callable[[argparse.ArgumentParser], None]] = []

    def defer(self, add_flags: Callable[[argparse.ArgumentParser], None]) -> None:
        self._deferred.append(add_flags)

    def ensure_flags(self) -> None:
        while self._deferred:
            self._deferred.pop(0)(self)

    def parse_known_args(self, args=None, namespace=None):
        self.ensure_flags()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self.ensure_flags()
        return super().format_usage()

    def format_help(self) -> str:
        self.ensure_flags()
        return super().format_help()


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows each flag's default, except where it says nothing: None (the help says what None means), an
    on/off flag that is off, or a help that already states it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        off_switch = isinstance(action, argparse._StoreTrueAction)
        if action.default is None or off_switch or "(default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def field_docs(cls: type) -> dict[str, str]:
    """Field name → the docstring under its annotation, for `cls` and its dataclass bases."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for node, after in itertools.pairwise(body):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):
                docs[node.target.id] = " ".join(inspect.cleandoc(after.value.value).split())
    return docs


def field_default(field: dataclasses.Field) -> Any:
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return None if field.default is dataclasses.MISSING else field.default


class _Store(argparse.Action):
    """Stores the value (a tuple for several values) and records that the flag was given."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, tuple(values) if isinstance(values, list) else values)
        _mark_given(namespace, self.dest)


class _Collect(argparse.Action):
    """A repeatable flag: each value joins the tuple, or each (key, value) pair the dict, given so far."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        if not _was_given(namespace, self.dest):  # the first use replaces the default
            setattr(namespace, self.dest, {} if isinstance(self.default, dict) else ())
        current = getattr(namespace, self.dest)
        if isinstance(current, dict):
            key, value = values
            setattr(namespace, self.dest, {**current, key: value})
        else:
            setattr(namespace, self.dest, (*current, values))
        _mark_given(namespace, self.dest)


class _Switch(argparse.BooleanOptionalAction):
    def __call__(self, parser, namespace, values, option_string=None) -> None:
        super().__call__(parser, namespace, values, option_string)
        _mark_given(namespace, self.dest)


def _mark_given(namespace: argparse.Namespace, dest: str) -> None:
    given = set(getattr(namespace, GIVEN, ()))
    setattr(namespace, GIVEN, given | {dest})


def _was_given(namespace: argparse.Namespace, dest: str) -> bool:
    return dest in getattr(namespace, GIVEN, ())


def given_fields(args: argparse.Namespace) -> set[str]:
    """Names of the fields whose flags were on the command line (not left at their defaults)."""
    return set(getattr(args, GIVEN, ()))


def _optional(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse_or_none(text: str) -> Any:
        return None if text.strip().lower() == "none" else parse(text)

    parse_or_none.__name__ = getattr(parse, "__name__", "value")  # argparse names the type in its errors
    return parse_or_none


def _unwrap_optional(hint: Any) -> tuple[Any, bool]:
    """(T, True) for `T | None`, else (hint, False)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0], True
    return hint, False


def _flag_arguments(name: str, hint: Any, spec: FlagSpec) -> dict[str, Any]:
    """The add_argument keywords (type, nargs, choices, action) for a field of type `hint`."""
    hint, optional = _unwrap_optional(hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    keywords: dict[str, Any] = {"action": _Store}
    if spec.parse is not None:
        keywords["type"] = spec.parse
    elif hint is bool:
        return {"action": _Switch}
    elif origin is typing.Literal:
        keywords.update(type=type(args[0]), choices=args)
    elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        keywords.update(type=args[0], nargs="+" if spec.required else "*")
    elif origin is tuple and args:
        keywords.update(type=args[0], nargs=len(args))
    elif hint in (int, float, str):
        keywords["type"] = hint
    else:
        raise TypeError(f"config field '{name}': no command-line form for {hint!r}; give it a FlagSpec parse")
    if spec.choices is not None:
        keywords["choices"] = spec.choices
    if optional:
        keywords["type"] = _optional(keywords["type"])
        if "choices" in keywords:
            keywords["choices"] = (*keywords["choices"], None)
    if spec.repeat:
        keywords.update(action=_Collect)
        keywords.pop("nargs", None)
    return keywords


def add_config_flags(parser: argparse.ArgumentParser, cls: type, specs: dict[str, FlagSpec] | None = None,
                     skip: Sequence[str] = ()) -> None:
    """One flag per field of the dataclass `cls` (except `skip`), default and help from the field."""
    specs, docs = specs or {}, field_docs(cls)
    parser.formatter_class = DefaultsHelpFormatter  # the defaults shown come from the fields too
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if field.name in skip or not field.init:
            continue
        spec = specs.get(field.name, FlagSpec())
        keywords = _flag_arguments(field.name, hints[field.name], spec)
        if field.name not in docs:
            raise TypeError(f"config field {cls.__name__}.{field.name} has no docstring to use as its help")
        help_text = docs[field.name].replace("%", "%%")  # argparse %-formats help strings
        parser.add_argument(flag_of(field.name, specs), dest=field.name,
                            default=field_default(field), help=help_text, required=spec.required,
                            metavar=spec.metavar, **keywords)


def flag_of(name: str, specs: dict[str, FlagSpec]) -> str:
    """The flag of field `name`: its spec's, else --name-with-dashes."""
    spec = specs.get(name)
    return (spec.flag if spec else None) or "--" + name.replace("_", "-")


def flag_names(names: Sequence[str], specs: dict[str, FlagSpec]) -> str:
    """"--a, --b and --c": the flags of `names`, for messages."""
    flags = [flag_of(name, specs) for name in names]
    return ", ".join(flags[:-1]) + " and " + flags[-1] if len(flags) > 1 else "".join(flags)


def config_from_args(cls: type, args: argparse.Namespace, skip: Sequence[str] = (), **values: Any) -> Any:
    """The config built from the parsed flags of `add_config_flags`; `values` replace or add fields."""
    names = [f.name for f in dataclasses.fields(cls) if f.init and f.name not in skip]
    return cls(**{**{name: getattr(args, name) for name in names}, **values})


def given_values(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The values of those of `names` whose flags were given: the changes a resumed run takes from the command."""
    given = given_fields(args)
    return {name: getattr(args, name) for name in names if name in given}


def threads_or_default(text: str) -> int | None:
    """A thread count; 0 (or "none") leaves the choice to the library."""
    count = int(text)
    return None if count == 0 else count
