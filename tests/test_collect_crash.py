"""Crash safety of `python -m host.collect record` (issue #14): a recorder killed with
SIGKILL at a random moment, in steady streaming or right after the port came back
from an unplug (while it asks the reopened port for HELLO), loses at most the last
second of what the coordinator sent. A real pty stands in for the USB adapter, read
through pyserial by the recorder in a subprocess.

The moments are drawn at random on every run; the seed is in every failure message
(set KILL9_SEED to replay one)."""

from __future__ import annotations

import os
import random
import signal
import time

import pytest
from support.recorder import start_recorder, wait_for_port_open
from support.streams import Player, PtyDevice, coordinator_stream

from host.link.protocol import Reading, decode_all
from host.link.rawlog import read_raw_log, serial_bytes

pytestmark = pytest.mark.slow  # recorders killed mid-run in subprocesses

SEED = int(os.environ.get("KILL9_SEED", random.SystemRandom().randrange(1 << 30)))
LOSS_BOUND_S = 1.0


@pytest.fixture
def device(tmp_path):
    dev = PtyDevice(tmp_path / "ttyUSB-coordinator")
    yield dev
    dev.close()


def _sent_before(player: Player, t: float) -> int:
    """Bytes the player had written into the pty by wall time t."""
    return max((n for at, n in player.sent if at <= t), default=0)


def _wait_recorded(out, n_bytes: int, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (out / "raw.bin").is_file() and len(serial_bytes(read_raw_log(
                out / "raw.bin"))) >= n_bytes:
            return
        time.sleep(0.05)
    raise AssertionError(f"the recorder never wrote the first {n_bytes} bytes")


def _kill(proc) -> float:
    killed_at = time.monotonic()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    return killed_at


def _check(recorded: bytes, sent: bytes, must_have: int, what: str) -> None:
    """`recorded` is a prefix of `sent` (byte for byte) holding at least its first
    `must_have` bytes."""
    assert sent.startswith(recorded), f"{what}: recorded bytes that were never sent"
    lost = decode_all(sent[len(recorded):must_have])[0] if len(recorded) < must_have else []
    assert len(recorded) >= must_have, (
        f"{what}: {must_have - len(recorded)} bytes ({len(lost)} frames) sent more than "
        f"{LOSS_BOUND_S} s before the kill are missing from raw.bin (KILL9_SEED={SEED})")


@pytest.mark.parametrize("trial", range(2))
def test_kill9_in_steady_streaming_loses_at_most_a_second(device, tmp_path, trial):
    rng = random.Random(SEED * 10 + trial)
    stream = coordinator_stream(8.0, seed=trial)
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)
    player = Player(device, stream.chunks, speed=1.0)
    player.start()
    delay = rng.uniform(1.2, 4.0)
    time.sleep(delay)
    killed_at = _kill(proc)
    player.stop.set()
    player.join()
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    must_have = _sent_before(player, killed_at - LOSS_BOUND_S)
    assert must_have > 0
    _check(recorded, stream.data, must_have, f"killed {delay:.2f} s into the stream")
    messages, stats = decode_all(recorded)
    assert stats.crc_failures == 0 and any(isinstance(m, Reading) for m in messages)


def boot_noise(seconds: float, start_t: float) -> list[tuple[float, bytes]]:
    """What an ESP8266 prints while it boots after the port's DTR reset it (ROM text at
    74880 baud, garbage at 115200): bytes, no frame; a final 0x00 ends the junk."""
    junk = b"\xf2\x8c\x1c ets Jan  8 2013,rst cause:2, boot mode:(3,6)\r\n"
    count = int(seconds / 0.02)
    return [(start_t - seconds + 0.02 * k, junk + (b"\x00" if k == count - 1 else b""))
            for k in range(count)]


NOISE_S = 0.8


@pytest.mark.parametrize("trial", range(3))
def test_kill9_right_after_a_reconnect_loses_at_most_a_second(device, tmp_path, trial):
    """The replugged coordinator boots (0.8 s of noise), then streams; it never answers
    HELLO, so the recorder's probe of the reopened port runs until 1 s after the first
    valid frame. Killed inside that probe, the recorder must already have written
    everything it read more than a second before."""
    rng = random.Random(SEED * 10 + 5 + trial)
    stream = coordinator_stream(6.0, seed=10 + trial)
    half = len(stream.chunks) // 3
    first_part = stream.chunks[:half]
    second_part = boot_noise(NOISE_S, stream.chunks[half][0]) + stream.chunks[half:]
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)
    first = Player(device, first_part, speed=2.0)
    first.run()
    first_bytes = b"".join(c for _, c in first_part)
    _wait_recorded(out, len(first_bytes))  # the recorder has it all before the unplug
    device.unplug()
    time.sleep(0.3)
    device.plug()
    wait_for_port_open(device, proc, timeout_s=10.0)  # reopened and asking for HELLO
    second = Player(device, second_part, speed=1.0)
    second.start()
    delay = rng.uniform(1.1, NOISE_S + 0.9)  # inside the probe, past the 1 s bound
    time.sleep(delay)
    killed_at = _kill(proc)
    second.stop.set()
    second.join()
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    assert recorded.startswith(first_bytes), f"bytes from before the unplug lost ({SEED})"
    names = [e["event"] for _, e in read_raw_log(out / "raw.bin").events()]
    assert names[:3] == ["recording_started", "port_lost", "port_reopened"], names
    _check(recorded[len(first_bytes):], b"".join(c for _, c in second_part),
           _sent_before(second, killed_at - LOSS_BOUND_S),
           f"killed {delay:.2f} s after the reconnect")


def test_raw_bin_that_cannot_be_written_stops_the_recording_and_says_so(device, tmp_path):
    """A full disk (here: a file size limit) ends the recording at once, with one line,
    instead of reading on into a queue that nothing writes."""
    import resource
    import subprocess
    import sys

    from support.recorder import ROOT

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    out = tmp_path / "session"
    proc = subprocess.Popen([sys.executable, "-m", "host.collect", "--port", str(device.link),
                             "--out", str(out), "--quiet"], cwd=ROOT, preexec_fn=limit,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_port_open(device, proc)
    player = Player(device, coordinator_stream(30.0).chunks, speed=10.0)
    player.start()
    _, err = proc.communicate(timeout=30)
    player.stop.set()
    # With the recorder gone nothing reads the pty: the player may be blocked in a write
    # that fills its buffer (a daemon thread; the device's teardown closes the pty).
    player.join(timeout=5)
    assert proc.returncode == 1, err
    assert f"{out / 'raw.bin'}: write failed (File too large)" in err
    assert "(raw.bin write failed)" in err and "Traceback" not in err
    assert 15_000 < (out / "raw.bin").stat().st_size <= 20_000


def test_session_json_is_never_seen_half_written(tmp_path):
    """session.json is rewritten while recording (HELLO, the end); a reader at any moment,
    or a crash at any moment, sees a whole file: the old one or the new one."""
    import json
    import threading

    from host.core.session import META_FILE, read_meta, write_meta
    from host.sim.generate import simulate
    from host.sim.scenario import load_scenario

    meta = simulate(load_scenario(None), 0, 0.05, 0).meta
    write_meta(tmp_path, meta)
    stop, seen, bad = threading.Event(), [0], []

    def reader() -> None:
        while not stop.is_set():
            try:
                json.loads((tmp_path / META_FILE).read_text())
                seen[0] += 1
            except json.JSONDecodeError as exc:  # a truncated or empty file
                bad.append(str(exc))

    thread = threading.Thread(target=reader)
    thread.start()
    for k in range(300):
        meta.extra["duration_s"] = float(k)
        meta.extra["padding"] = "x" * (k * 37 % 5000)  # the size changes every time
        write_meta(tmp_path, meta)
    stop.set()
    thread.join()
    assert not bad and seen[0] > 0
    assert read_meta(tmp_path).extra["duration_s"] == 299.0
    assert sorted(p.name for p in tmp_path.iterdir()) == [META_FILE]  # no temporary left


def test_auto_detected_coordinator_hands_over_its_reads_promptly_after_a_reconnect(
        tmp_path, monkeypatch):
    """Without --port the reopened port is found again by detection, which stops at the
    first valid frame (the HELLO check then streams): every byte the source read after
    the reconnect is handed out within a second of being sent, the boot noise before
    that first frame included."""
    import threading

    import serial.tools.list_ports
    from serial.tools.list_ports_common import ListPortInfo

    from host.link.serial_port import SerialSource

    device = PtyDevice(tmp_path / "ttyUSB3")
    info = ListPortInfo(str(device.link), skip_link_detection=True)
    info.vid, info.pid = 0x1A86, 0x7523  # a CH340, as on many ESP8266 boards
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda: [info])
    stream = coordinator_stream(5.0, seed=4)
    third = len(stream.chunks) // 3
    first_part = stream.chunks[:third]
    second_part = boot_noise(0.5, stream.chunks[third][0]) + stream.chunks[third:]
    players: list[Player] = []

    def coordinator(chunks) -> None:  # starts once the port is open and asked for HELLO
        deadline = time.monotonic() + 10
        while not device.drain_input() and time.monotonic() < deadline:
            time.sleep(0.01)
        players.append(Player(device, chunks, speed=1.0))
        players[-1].run()

    feeder = threading.Thread(target=coordinator, args=(first_part,), daemon=True)
    feeder.start()
    source = SerialSource(None)
    source.open()
    received: list[tuple[float, int, bool]] = []  # (when handed out, bytes so far, reopened)
    stop = threading.Event()

    def consume() -> None:
        total, reopened = 0, False
        for item in source.items(stop):
            if hasattr(item, "data"):
                total += len(item.data)
                received.append((time.monotonic(), total, reopened))
            elif item.name == "port_reopened":
                reopened, total = True, 0

    consumer = threading.Thread(target=consume, daemon=True)
    consumer.start()
    try:
        feeder.join()
        time.sleep(0.5)
        device.unplug()
        time.sleep(0.3)
        device.plug()
        feeder = threading.Thread(target=coordinator, args=(second_part,), daemon=True)
        feeder.start()
        feeder.join()
        time.sleep(0.5)
    finally:
        stop.set()
        consumer.join(timeout=5)
        source.close()
        device.close()
    after = [(t, n) for t, n, reopened in received if reopened]
    sent = b"".join(c for _, c in second_part)
    assert after and after[-1][1] == len(sent)  # everything, noise included
    lags = []
    for sent_at, n_sent in players[-1].sent:
        handed_at = next(t for t, n in after if n >= n_sent)
        lags.append(handed_at - sent_at)
    assert max(lags) < LOSS_BOUND_S, f"held {max(lags):.2f} s before it was handed out"
