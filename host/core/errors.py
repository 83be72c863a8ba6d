"""The one error root of the package, and the error for bad input that names where.

Every error a user can cause with a file, a port or a command-line value derives from
`WifiDistanceError`; the command-line tools catch it and print one line
(`PROG: error: FILE[:LINE]: what is wrong`) with exit status 2 (`host.core.cli`).
Anything else escaping a tool is a bug in the tool.
"""

from __future__ import annotations

import json
from pathlib import Path


class WifiDistanceError(Exception):
    """Root of every error the package raises for bad input or an unmet check.

    str() is one line. `exit_status` is what a command-line tool exits with."""

    exit_status = 2


class InputError(WifiDistanceError, ValueError):
    """A file (or a value) that cannot be used, with where it is wrong."""

    def __init__(self, message: str, path: Path | str | None = None,
                 line: int | None = None) -> None:
        self.message = message
        self.path = None if path is None else Path(path)
        self.line = line
        super().__init__(self.where() + message)

    def where(self) -> str:
        """`FILE:LINE: ` (or `FILE: `, or nothing) to put before the message."""
        if self.path is None:
            return ""
        return f"{self.path}:{self.line}: " if self.line is not None else f"{self.path}: "


def one_line(text: object, limit: int = 240) -> str:
    """An exception's text squeezed onto one line (onnx/ORT errors span many)."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def read_json_file(path: Path | str, error: type[InputError] = InputError) -> object:
    """A JSON file's contents; a file that is not UTF-8 or not JSON raises `error`
    naming the file (and the line, for bad JSON). A missing file is the OSError it is."""
    path = Path(path)
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text ({exc.reason} at byte {exc.start})", path) from None
    except json.JSONDecodeError as exc:
        raise error(f"not valid JSON ({exc.msg})", path, exc.lineno) from None
    except RecursionError:
        raise error("JSON nested too deeply", path) from None


class SessionError(InputError):
    """A session directory that is missing files or holds malformed data
    (`SessionError(message, path, line)` renders `FILE:LINE: message`)."""
