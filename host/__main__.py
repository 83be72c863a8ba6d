"""`wifi-distance TOOL [ARGS...]` (or `python -m host TOOL ...`): every tool under one command.

Each tool is also `python -m host.TOOL` (and `python -m export`), as the README uses.
"""

from __future__ import annotations

import importlib
import sys

from host.core.cli import EXIT_BAD_INPUT, PACKAGE, package_version, report_error

# tool name -> the module whose main(argv) runs it
TOOLS = {
    "collect": "host.collect.__main__",
    "sim": "host.sim.__main__",
    "train": "host.train.__main__",
    "evaluate": "host.evaluate.__main__",
    "export": "export.__main__",
    "infer": "host.infer.__main__",
    "bench": "host.bench.__main__",
    "release": "host.release.__main__",
    "dashboard": "host.dashboard.__main__",
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--version"]:
        print(f"{PACKAGE} {package_version()}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: {PACKAGE} TOOL [ARGS...]   (TOOL --help for its options)\n"
              f"tools: {', '.join(TOOLS)}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in TOOLS:
        report_error(PACKAGE, f"no tool {name!r} (have: {', '.join(TOOLS)})")
        return EXIT_BAD_INPUT
    return int(importlib.import_module(TOOLS[name]).main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
