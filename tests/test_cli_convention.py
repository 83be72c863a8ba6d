"""Every tool answers --version, and its --help states each default once (argparse's
"(default: X)", never a hand-written copy beside it)."""

from __future__ import annotations

import importlib
import re

import pytest

TOOLS = [  # (module with main(argv), argv before the option, the name --version prints)
    ("host.collect.__main__", [], "host.collect"),
    ("host.collect.__main__", ["record"], "host.collect"),
    ("host.collect.__main__", ["calibrate"], "host.collect"),
    ("host.collect.__main__", ["dump"], "host.collect"),
    ("host.collect.__main__", ["rebuild"], "host.collect"),
    ("host.collect.__main__", ["import-sankhe2019"], "host.collect"),
    ("host.sim.__main__", ["session"], "host.sim"),
    ("host.sim.__main__", ["frames"], "host.sim"),
    ("host.sim.__main__", ["stats"], "host.sim"),
    ("host.sim.__main__", ["crb"], "host.sim"),
    ("host.sim.__main__", ["report"], "host.sim"),
    ("host.train.__main__", [], "host.train"),
    ("host.evaluate.__main__", [], "host.evaluate"),
    ("host.infer.__main__", [], "host.infer"),
    ("export.__main__", [], "export"),
    ("host.bench.__main__", ["calibration"], "host.bench calibration"),
    ("host.bench.__main__", ["camera"], "host.bench camera"),
    ("host.bench.__main__", ["infer"], "host.bench infer"),
    ("host.bench.__main__", ["sim"], "host.bench sim"),
    ("host.bench.__main__", ["train"], "host.bench train"),
    ("host.bench.__main__", ["mqtt"], "host.bench mqtt"),
    ("host.bench.__main__", ["warmup"], "host.bench warmup"),
    ("host.release.__main__", [], "host.release"),
    ("host.sim.sil_recording", [], "host.sim.sil_recording"),
    ("host.dashboard.__main__", [], "host.dashboard"),
]


def test_every_tool_of_the_wifi_distance_command_is_covered() -> None:
    from host.__main__ import TOOLS as COMMAND_TOOLS

    assert set(COMMAND_TOOLS.values()) <= {module for module, _, _ in TOOLS}


def _run(module: str, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code in (0, None)
    return capsys.readouterr().out


@pytest.mark.parametrize(("module", "prefix", "name"), TOOLS)
def test_version_and_help(module: str, prefix: list[str], name: str,
                          capsys: pytest.CaptureFixture[str]) -> None:
    version = _run(module, [*prefix, "--version"], capsys)
    assert re.fullmatch(rf"{re.escape(name)} \(wifi-distance\) \S+\n", version), version
    text = " ".join(_run(module, [*prefix, "--help"], capsys).split())
    assert not re.search(r"\(default[^()]*\)\s*\(default:", text), text  # said twice
    assert not re.search(r"\(default [^:)]+\)", text), text  # "(default 30)" by hand
