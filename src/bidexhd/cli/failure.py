"""Turn any exception into the one line the CLI prints: our InputErrors already are one; for the rest the type
is named where the message alone says too little (`[Errno 21] Is a directory: 'x'`, a bare `'tool_pos'`)."""

from __future__ import annotations

from bidexhd.errors import InputError

_MAX_LENGTH = 400
DEBUG_HINT = "run with --debug for the traceback"


def one_line(error: BaseException) -> str:
    """The message, on one line; a hint to --debug for errors that are not about the user's input."""
    if isinstance(error, InputError):
        return _clip(str(error))
    if isinstance(error, OSError) and error.strerror:
        where = f"{error.filename}: " if error.filename is not None else ""
        return _clip(f"{where}{error.strerror}")
    if isinstance(error, KeyError):
        message = str(error.args[0]) if error.args else ""
        return _clip(message if " " in message else f"missing key {error}")
    if isinstance(error, ValueError | RuntimeError):
        return _clip(str(error) or type(error).__name__)
    return _clip(f"{type(error).__name__}: {error}") + f" ({DEBUG_HINT})"


def _clip(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= _MAX_LENGTH else text[: _MAX_LENGTH - 1] + "…"
