"""Every message a newcomer meets first is one line that says the next step (issue 26):
a misspelt option, a serial port that is not there, no coordinator on USB, a camera
that cannot be opened, a broker that does not answer (the web port in use is in
test_live_web.py)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import serial.tools.list_ports
from support.live import Tool, free_port, wait_for

from host.collect.__main__ import main as collect_main
from host.infer.__main__ import main as infer_main
from host.link.detect import candidate_ports
from host.sim.__main__ import main as sim_main


def _one_error_line(capsys: pytest.CaptureFixture[str], run, argv: list[str]) -> str:  # noqa: ANN001
    with pytest.raises(SystemExit) as stop:
        run(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err  # no 13-line usage before it
    return err.strip()


def test_a_misspelt_option_names_the_one_meant(capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_error_line(capsys, infer_main, ["--replya", "sessions/day1"])
    assert line == ("host.infer: error: unrecognized arguments: --replya sessions/day1 "
                    "(did you mean --replay?); `python -m host.infer --help` lists every "
                    "option")
    assert "did you mean --speed?" in _one_error_line(capsys, infer_main, ["--spede=4"])
    line = _one_error_line(capsys, sim_main, ["sesion"])
    assert "invalid choice: 'sesion'" in line and "(did you mean session?)" in line
    # nothing close: no guess, still the pointer to --help
    line = _one_error_line(capsys, infer_main, ["--zzzzzz"])
    assert "did you mean" not in line and line.endswith("lists every option")


def _missing_device() -> str:
    path = Path("/dev/ttyUSB-wifi-distance-missing")
    assert not path.exists()
    return str(path)


def test_a_missing_serial_port_says_plug_it_in_or_auto(capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    port = _missing_device()
    for tool, run, argv in (("host.infer", infer_main, ["--port", port]),
                            ("host.collect", collect_main, ["--out", "unused", "--port", port])):
        assert run(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert err.startswith(f"{tool}: error: cannot open serial port {port}: no such "
                              "device; is the board plugged in? `--port auto`"), err
        assert "Errno" not in err  # pyserial's own text said it twice
    assert not Path("unused").exists()


@pytest.mark.skipif(bool(candidate_ports()), reason="a CP210x/CH340 adapter is attached")
def test_port_auto_lists_the_ports_it_saw(capsys: pytest.CaptureFixture[str]) -> None:
    assert infer_main(["--port", "auto"]) == 2
    err = capsys.readouterr().err
    seen = ", ".join(sorted(p.device for p in serial.tools.list_ports.comports())) or "none"
    assert err.count("\n") == 1 and f"(serial ports seen: {seen})" in err, err
    assert "is the board plugged in?" in err and "--port /dev/ttyUSB0" in err


@pytest.mark.slow  # two subprocesses
def test_a_camera_that_is_not_there_gets_a_hint_not_opencv_warnings(tmp_path: Path) -> None:
    index = next(i for i in range(9, 64) if not Path(f"/dev/video{i}").exists())
    cal = tmp_path / "cal.json"
    done = subprocess.run([sys.executable, "-m", "host.collect", "calibrate", "--camera",
                           str(index), "--points", "10,10", "90,10", "90,90", "10,90",
                           "--out", str(cal)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and cal.exists()  # --points alone still calibrates
    assert "WARN" not in done.stderr and "VIDEOIO" not in done.stderr, done.stderr
    assert f"camera {index}: no /dev/video{index} (video devices seen: " in done.stderr
    assert "is the camera plugged in? `--camera N` picks another index" in done.stderr
    record = subprocess.run([sys.executable, "-m", "host.collect", "--out",
                             str(tmp_path / "day1"), "--camera", str(index), "--calibration",
                             str(cal), "--port", _missing_device()],
                            capture_output=True, text=True, timeout=60)
    assert record.returncode == 2 and record.stderr.count("\n") == 1, record.stderr
    assert "is the camera plugged in?" in record.stderr and "WARN" not in record.stderr


@pytest.mark.slow  # host.infer as a subprocess
def test_an_unreachable_broker_says_how_to_start_one() -> None:
    port = free_port()  # nothing listens there
    infer = Tool("host.infer", "--quiet", "--mqtt", f"mqtt://127.0.0.1:{port}")
    try:
        line = wait_for(lambda: next((ln for ln in infer.lines if "cannot reach" in ln), None),
                        60, "the unreachable-broker note")
    finally:
        infer.interrupt()
    assert re.fullmatch(rf"# MQTT: cannot reach mqtt://127\.0\.0\.1:{port} yet; retrying "
                        r"\(.*\); check the host and port, or start a broker: "
                        rf"`mosquitto -p {port}` \(Debian: apt-get install mosquitto\)", line)
    assert sum("cannot reach" in ln for ln in infer.lines) == 1  # said once, not per retry
