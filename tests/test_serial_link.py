"""Serial sources in-process: URLs, globs, auto-detection by VID:PID + HELLO, replay."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
import serial.tools.list_ports
from serial.tools.list_ports_common import ListPortInfo
from support.streams import Player, PtyDevice, coordinator_stream

from host.link.detect import find_coordinator
from host.link.protocol import HelloRequest, Reading, decode_all, encode_frame
from host.link.rawlog import RawLogWriter
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import Chunk, LinkError, LinkEvent, StreamDecoder
from host.link.sources import open_source


def collect(source, stop: threading.Event, until_bytes: int, timeout_s: float = 5.0):
    items, got = [], 0
    deadline = time.monotonic() + timeout_s
    for item in source.items(stop):
        items.append(item)
        got += len(item.data) if isinstance(item, Chunk) else 0
        if got >= until_bytes or time.monotonic() > deadline:
            break
    return items


def test_loop_url_echoes_through_the_same_code(tmp_path):
    source = open_source("loop://")
    source.open()
    frames = b"".join(encode_frame(m) for m in coordinator_stream(0.5).messages)
    source.write(frames)
    hello = source.probe(timeout_s=1.0)
    assert hello is not None and hello.mac == "5c:cf:7f:01:02:03"
    request = encode_frame(HelloRequest())  # the probe's own request, echoed by loop://
    items = collect(source, threading.Event(), len(frames) + len(request))
    data = b"".join(i.data for i in items if isinstance(i, Chunk))
    assert data == frames + request  # the probe's bytes are handed out, not swallowed
    source.close()


def test_socket_url(tmp_path):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    frames = b"".join(encode_frame(m) for m in coordinator_stream(0.3).messages)

    def serve() -> None:
        conn, _ = server.accept()
        conn.recv(16)  # the HELLO request
        conn.sendall(frames)
        time.sleep(0.5)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    source = SerialSource(f"socket://127.0.0.1:{server.getsockname()[1]}", reconnect=False)
    source.open()
    assert source.probe(timeout_s=2.0) is not None
    items = list(source.items(threading.Event()))  # ends when the peer closes
    data = b"".join(i.data for i in items if isinstance(i, Chunk))
    assert data == frames
    assert isinstance(items[-1], LinkEvent) and items[-1].name == "port_lost"


def test_a_glob_picks_the_port_and_a_missing_one_is_a_clear_error(tmp_path):
    dev = PtyDevice(tmp_path / "ttyUSB7")
    try:
        source = SerialSource(str(tmp_path / "ttyUSB*"))
        source.open()
        assert source.device == str(tmp_path / "ttyUSB7")
        source.close()
    finally:
        dev.close()
    with pytest.raises(LinkError, match="no serial port matches"):
        SerialSource(str(tmp_path / "ttyACM*")).open()


def fake_port(device: str, vid: int | None, pid: int | None) -> ListPortInfo:
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid = vid, pid
    return info


def test_auto_detect_skips_foreign_adapters_and_silent_ports(tmp_path, monkeypatch):
    """Enumeration is faked (no USB here); the ports themselves are real ptys."""
    silent = PtyDevice(tmp_path / "a-silent")  # probed first: a CH340 that is not a coordinator
    coordinator = PtyDevice(tmp_path / "coordinator")  # a CP210x that is
    other = PtyDevice(tmp_path / "ftdi")  # an FTDI adapter: never even opened
    ports = [fake_port(str(other.link), 0x0403, 0x6001), fake_port(str(silent.link), 0x1A86,
                                                                       0x7523),
             fake_port(str(coordinator.link), 0x10C4, 0xEA60)]
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda: ports)
    stream = coordinator_stream(3.0)

    def answer() -> None:
        while not coordinator.drain_input():  # wait for the HELLO request
            time.sleep(0.01)
        Player(coordinator, stream.chunks, speed=4.0).run()

    threading.Thread(target=answer, daemon=True).start()
    try:
        found = find_coordinator(timeout_s=1.0)
        assert found.device == str(coordinator.link) and found.adapter == "CP210x"
        assert found.hello is not None
        asked = silent.drain_input()  # it was asked (again while it stayed silent)
        request = encode_frame(HelloRequest())
        assert asked and asked == request * (len(asked) // len(request))
        assert other.drain_input() == b""
        found.connection.close()
    finally:
        for d in (silent, coordinator, other):
            d.close()


def test_auto_detect_without_adapters_says_so(monkeypatch):
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda: [])
    with pytest.raises(LinkError, match="CP210x .* CH340"):
        SerialSource(None).open()


def test_replay_plays_back_with_timing_and_events(tmp_path):
    stream = coordinator_stream(1.0)
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        for t, data in stream.chunks[: len(stream.chunks) // 2]:
            log.write_serial(t, data)
        log.write_event(0.6, "port_lost", port="/dev/ttyUSB0")
        for t, data in stream.chunks[len(stream.chunks) // 2:]:
            log.write_serial(t, data)
    fast = ReplaySource(path, speed=math.inf)
    fast.open()
    decoder = StreamDecoder()
    items = list(fast.items())
    readings = [m for item in items for _, m in decoder.feed(item) if isinstance(m, Reading)]
    assert readings == stream.readings
    assert [i.name for i in items if isinstance(i, LinkEvent)] == ["port_lost"]
    assert decoder.stats.crc_failures == 0
    span = stream.chunks[-1][0] - stream.chunks[0][0]
    paced = ReplaySource(path, speed=4.0)
    paced.open()
    start = time.monotonic()
    assert len(list(paced.items())) == len(items)
    assert time.monotonic() - start >= 0.95 * span / 4.0  # waits for each record's time
    assert open_source(str(tmp_path)).__class__ is ReplaySource  # a session directory too


@pytest.mark.slow
def test_unplug_reopens_through_the_link_within_two_seconds(tmp_path):
    dev = PtyDevice(tmp_path / "ttyUSB0")
    source = SerialSource(str(dev.link))
    source.open()
    stop = threading.Event()
    items: list = []
    reader = threading.Thread(target=lambda: items.extend(source.items(stop)), daemon=True)
    reader.start()
    first = encode_frame(coordinator_stream(0.1).readings[0])
    dev.write(first)
    time.sleep(0.2)
    dev.unplug()
    time.sleep(0.3)
    dev.plug()
    replugged = time.monotonic()
    while not dev.drain_input():  # the reopened source asks for HELLO again
        assert time.monotonic() - replugged < 2.0, "not reopened within 2 s"
        time.sleep(0.01)
    dev.write(first)
    time.sleep(0.2)
    stop.set()
    reader.join(timeout=2)
    source.close()
    dev.close()
    names = [i.name for i in items if isinstance(i, LinkEvent)]
    assert names == ["port_lost", "port_reopened"]
    data = [i.data for i in items if isinstance(i, Chunk)]
    assert decode_all(b"".join(data))[0] == [decode_all(first)[0][0]] * 2
