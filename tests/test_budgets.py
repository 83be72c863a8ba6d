"""Every number that sizes work is checked against its physical range before anything is
allocated or looped over (host/core/limits.py), and a gap in time is a gap: rebuild
derives no ticks across it, the replay skips it (fast and paced), training windows do
not span it. The held-out kinds of file a reviewer would try, table by table."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from support.live import Tool
from support.sessions import write_synthetic_session

from host.collect.__main__ import main as collect_main
from host.core.camera_file import read_camera
from host.core.limits import GAP_S, SESSION_MAX_ROWS, LimitError
from host.core.session import SessionError, SessionMeta, load_session, read_meta
from host.evaluate.__main__ import main as evaluate_main
from host.learning.dataset import make_windows, prepare_session
from host.link.rawlog import RawLogWriter, read_raw_log
from host.link.ticks import tick_grid
from host.train.__main__ import main as train_main

pytestmark = pytest.mark.slow  # host.infer subprocesses on long recordings

DEMO = Path(__file__).resolve().parent.parent / "host" / "data" / "demo"
META = {"name": "s", "source": "collect", "wap": {"x_m": 0, "y_m": 0},
        "nodes": [{"node_id": 0, "role": "target"}]}


@pytest.mark.parametrize("tick_s, ok", [
    (1e-7, False), (1e-9, False), (0.0009, False), (10.5, False), (1e6, False),
    (float("inf"), False), (0.001, True), (0.05, True), (1.049, True), (10.0, True),
])
def test_session_tick_s(tick_s: float, ok: bool) -> None:
    if ok:
        assert SessionMeta.from_dict({**META, "tick_s": tick_s}).tick_s == tick_s
    else:
        with pytest.raises(SessionError, match="tick_s .* is not a number of seconds in "
                                               "0.001-10"):
            SessionMeta.from_dict({**META, "tick_s": tick_s}, "session.json")


@pytest.mark.parametrize("row, line, needle", [
    ("1e7,1.0,1.0,1.0", 3, "outside a session's span"),
    ("1e12,1.0,1.0,1.0", 3, "outside a session's span"),
    ("-5,1.0,1.0,1.0", 2, "outside a session's span"),
])
def test_camera_times_past_a_session(tmp_path: Path, row: str, line: int, needle: str) -> None:
    path = tmp_path / "camera.csv"
    first, second = ("-5,1,1,1", "0.1,1,1,1") if row.startswith("-") else ("0.1,1,1,1", row)
    path.write_text(f"t_s,x_m,y_m,quality\n{first}\n{second}\n")
    with pytest.raises(SessionError, match=rf"camera.csv:{line}: .*{needle}"):
        read_camera(path)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_session(tmp_path_factory.mktemp("good") / "day1", n_ticks=200)


def _edit_times(good: Path, tmp_path: Path, edit: object) -> Path:
    d = tmp_path / "s"
    shutil.copytree(good, d)
    lines = (d / "ticks.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for k, row in enumerate(rows):
        row[0] = repr(edit(k, float(row[0])))  # type: ignore[operator]
    (d / "ticks.csv").write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    return d


TICK_TIMES = {  # name: (t_s of row k, error needle and line; None: loads)
    "every t_s equal": (lambda k, t: 5.0, "ticks.csv:2: t_s: the median step"),
    "pairs of equal t_s": (lambda k, t: 0.12 * (k // 2), "ticks.csv:2: t_s: the median"),
    "a row at 1e7 s": (lambda k, t: t if k < 150 else 1e7, "ticks.csv:152: t_s 1e+07 is "
                                                            "outside"),
    "a 1e5 s gap": (lambda k, t: t if k < 100 else t + 1e5, None),
}


@pytest.mark.parametrize("case", list(TICK_TIMES))
def test_tick_times(good: Path, tmp_path: Path, case: str,
                    capsys: pytest.CaptureFixture[str]) -> None:
    edit, needle = TICK_TIMES[case]
    d = _edit_times(good, tmp_path, edit)
    if needle is None:
        return
    with pytest.raises(SessionError, match=re.escape(needle)):
        load_session(d)
    for main, args in ((train_main, ["--out", str(tmp_path / "run")]),
                       (evaluate_main, ["--onnx", "models/lstm.onnx"])):
        assert main(["--data", str(d), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_training_windows_do_not_span_a_gap(good: Path, tmp_path: Path) -> None:
    clean = make_windows([prepare_session(load_session(good))], 20)
    gap = _edit_times(good, tmp_path, TICK_TIMES["a 1e5 s gap"][0])
    split = make_windows([prepare_session(load_session(gap))], 20)
    assert len(clean) - len(split) == 19  # the windows holding the jump, no more
    assert not np.any((split.t_s > 12.0) & (split.t_s < 1e5))


@pytest.mark.parametrize("times, tick_s, rows", [
    ([0.0, 1.0], 0.1, 11),
    ([0.0, 1.0, 1.0 + GAP_S + 1, 2.0 + GAP_S + 1], 0.5, 6),  # 3 + 3, none in the gap
    ([0.0, 6e5], 0.05, 2),  # a week apart: the two ends, not 12 million rows
    ([0.0, GAP_S - 1], 1.0, int(GAP_S)),  # under GAP_S: bridged as before
])
def test_tick_grid(times: list[float], tick_s: float, rows: int) -> None:
    assert len(tick_grid(np.array(times), tick_s)) == rows


@pytest.mark.parametrize("times, tick_s, error", [
    ([0.0, 1.0], 1e-7, "tick_s 1e-07 s is outside"),
    (np.arange(0.0, 6e5, 50.0), 0.001, f"more than {SESSION_MAX_ROWS}"),
])
def test_tick_grid_refuses_before_allocating(times: list[float], tick_s: float,
                                             error: str) -> None:
    with pytest.raises(LimitError, match=error):
        tick_grid(np.array(times), tick_s)


@pytest.fixture(scope="module")
def gapped(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo recording's first 3 s, then a jump of 5e5 s (6 days), then 3 s more."""
    d = tmp_path_factory.mktemp("gapped") / "rec"
    d.mkdir()
    meta = json.loads((DEMO / "session.json").read_text())
    (d / "session.json").write_text(json.dumps(meta))
    records = [r for r in read_raw_log(DEMO / "raw.bin").records if r.t_s < 3.0]
    with RawLogWriter(d / "raw.bin") as log:
        for shift in (0.0, 5e5):
            for r in records:
                log._write(r.t_s + shift, r.kind, r.payload)
    return d


def test_rebuild_derives_no_ticks_across_the_gap(gapped: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert collect_main(["rebuild", str(gapped)]) == 0
    ticks = load_session(gapped).ticks
    assert len(ticks) < 2 * 3.0 / read_meta(gapped).tick_s + 4  # two stretches of ~60
    assert np.diff(ticks.t_s).max() > 4.9e5


@pytest.mark.parametrize("speed", ["max", "1"])
def test_replay_skips_the_gap(gapped: Path, speed: str) -> None:
    tool = Tool("host.infer", "--replay", str(gapped / "raw.bin"), "--speed", speed,
                "--quiet", "--node-wait", "2.5")
    assert tool.proc.wait(60) == 0, tool.stderr
    tool.interrupt()
    assert re.search(r"time gap: 49999\d\.\d s without data skipped", tool.stderr)
    ticks = int(tool.stdout.split("end of source: ")[1].split(" ticks")[0])
    assert ticks < 2 * 3.0 / 0.05 + 4
