"""The errors a user can fix, one type per kind of input. Each message is one line naming the file (or the
config) and the field, so the CLI can print it as is. All are ValueErrors: callers that catch ValueError,
and tests that expect one, keep working."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Something the user gave is unusable: `where` (a file or a config) and its `field` say what."""

    def __init__(self, where: str | Path, field_name: str, problem: str):
        self.path = str(where)
        self.field = field_name
        self.problem = problem
        super().__init__(self.describe())

    def describe(self) -> str:
        return f"{self.path}: field '{self.field}': {self.problem}"


class DemonstrationError(InputError):
    """A demonstration file (or a raw dataset file it is read from) is unusable."""


class TaskSetError(InputError):
    """A task-set file is unusable."""


class CheckpointError(InputError):
    """A checkpoint file is unusable."""


class RunDirError(InputError):
    """A run directory cannot be used (a file stands where it should be, say)."""


class ArgumentError(InputError):
    """A config value (from a command-line option or a config file) is out of range; `where` is the config."""

    def describe(self) -> str:
        return f"{self.path}.{self.field}: {self.problem}"
