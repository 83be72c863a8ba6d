"""One convention for every command-line tool of the package.

Each tool builds its parser with `make_parser` (its defaults shown in --help, a
`--version`, argparse's own errors in the same form as ours) and runs its body
through `run_tool`, which turns any `WifiDistanceError` into one line on stderr,
`PROG: error: FILE[:LINE]: what is wrong`, and the error's exit status (2 for bad
input). Ctrl-C exits 130 with one line. Nothing else is caught: anything else is a
bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import difflib
import importlib.metadata
import math
import re
import sys
from collections.abc import Callable
from typing import NoReturn

from host.core.errors import WifiDistanceError

PACKAGE = "wifi-distance"
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def package_version() -> str:
    """The installed package's version (the source tree's when run uninstalled)."""
    try:
        return importlib.metadata.version(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


class HelpFormatter(argparse.RawDescriptionHelpFormatter,
                    argparse.ArgumentDefaultsHelpFormatter):
    """The module docstring as written, and every option's default after its help.

    An option without a value by default (None, or a flag's False) shows none: its help
    says in words what happens without it ("default: the paper's layout")."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class ToolParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors read `NAME: error: ...` like the tool's own: one
    line, with the option meant when a misspelt one is close to it, and where to look
    (the full usage is --help's job, not the error's)."""

    def __init__(self, *args: object, tool: str, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.tool = tool

    def error(self, message: str) -> NoReturn:
        hint = self.suggestion(message)
        self.exit(EXIT_BAD_INPUT, f"{self.tool}: error: {message}"
                  f"{f' (did you mean {hint}?)' if hint else ''}; "
                  f"`{self.prog} --help` lists every option\n")

    def suggestion(self, message: str) -> str | None:
        """The known option (or command) nearest to what an argparse error names."""
        if message.startswith("unrecognized arguments:"):
            words = [w.split("=", 1)[0] for w in message.split(":", 1)[1].split()
                     if w.startswith("-")]
            known = list(self._option_string_actions)
        elif m := re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message):
            words, known = [m.group(1)], re.findall(r"'([^']*)'", m.group(2))
        else:
            return None
        close = [c for w in words for c in difflib.get_close_matches(w, known, n=1)]
        return " / ".join(dict.fromkeys(close)) or None


def make_parser(tool: str, description: str | None, **kwargs: object) -> ToolParser:
    """The parser of tool `tool` (e.g. "host.train"), run as `python -m TOOL`."""
    kwargs.setdefault("formatter_class", HelpFormatter)
    parser = ToolParser(prog=f"python -m {tool}", description=description, tool=tool,
                        **kwargs)
    _add_version(parser)
    return parser


def _add_version(parser: ToolParser) -> None:
    parser.add_argument("--version", action="version",
                        version=f"{parser.tool} ({PACKAGE}) {package_version()}")
def _number(text: str, kind: type, low: float, low_ok: bool, what: str) -> int | float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if not math.isfinite(value) or value < low or (value == low and not low_ok):
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (`--iterations 0` is refused, not run)."""
    return int(_number(text, int, 1, True, "a positive integer"))


def non_negative_int(text: str) -> int:
    return int(_number(text, int, 0, True, "an integer >= 0"))


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    return float(_number(text, float, 0.0, False, "a positive number"))


def non_negative_float(text: str) -> float:
    return float(_number(text, float, 0.0, True, "a finite number >= 0"))


def report_error(tool: str, message: object) -> None:
    """Print one error line in the convention."""
    print(f"{tool}: error: {message}", file=sys.stderr)


def run_tool(tool: str, body: Callable[[], int]) -> int:
    """Run a tool's body; a WifiDistanceError (or an OSError on a named file) becomes one
    line and its exit status."""
    try:
        return body()
    except WifiDistanceError as exc:
        report_error(tool, exc)
        return exc.exit_status
    except OSError as exc:  # a file or device the user named that cannot be used
        where = f"{exc.filename}: " if exc.filename else ""
        report_error(tool, f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{tool}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def add_commands(parser: ToolParser, **kwargs: object) -> argparse._SubParsersAction:
    """Sub-commands whose parsers follow the same convention as `parser`."""
    def command_parser(**command_kwargs: object) -> ToolParser:
        command = ToolParser(tool=parser.tool, formatter_class=HelpFormatter,
                             **command_kwargs)
        _add_version(command)  # `TOOL COMMAND --version` answers too
        return command

    return parser.add_subparsers(parser_class=command_parser, **kwargs)  # type: ignore[call-overload]


def parse_speed(text: str) -> float:
    """A replay speed as every tool takes it (`--speed`): a factor of real time, or
    `max` (also `inf`, `0`) for as fast as possible (math.inf)."""
    if text.strip().lower() in ("max", "inf", "0"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a speed: {text!r} (a factor, or 'max')") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("speed must be > 0, or 'max'")
    return value
