"""Run one benchmark by name, or list them: `python -m host.bench [NAME] [ARGS...]`."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import host.bench
from host.core.cli import PACKAGE, package_version, run_tool
from host.core.errors import InputError


def available() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(host.bench.__path__)
                  if not m.name.startswith("_"))


def main(argv: list[str]) -> int:
    return run_tool("host.bench", lambda: _bench(argv))


def _bench(argv: list[str]) -> int:
    names = available()
    if argv and argv[0] == "--version":
        print(f"host.bench ({PACKAGE}) {package_version()}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m host.bench NAME [ARGS...]   (NAME --help for its options)")
        print("benchmarks: " + ", ".join(names))
        return 0
    name, rest = argv[0], argv[1:]
    if name not in names:
        raise InputError(f"no benchmark {name!r} (have: {', '.join(names)})")
    module = importlib.import_module(f"host.bench.{name}")
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
