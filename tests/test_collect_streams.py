"""Coordinator streams and a pseudo-terminal "USB device" for the collect tests.

`coordinator_stream` builds what a coordinator would put on the wire (HELLO at
boot, READINGs of five nodes every 50 ms, STATUS once a second) stamped with
host receive times that include a USB delay, using the real encoder. When the
firmware's SIL recordings exist in tests/data/*.raw they are used instead.
`PtyDevice` is a real pty pair whose slave is reached through a symlink, the
way udev's /dev/serial/by-id/ links name a USB adapter; unplugging closes the
pair, replugging opens a new one and repoints the link.
"""

from __future__ import annotations

from support.streams import NODE_IDS, coordinator_stream

from host.link.protocol import (
    decode_all,
)


def test_synthetic_stream_decodes_to_every_message():
    stream = coordinator_stream(2.0)
    messages, stats = decode_all(stream.data)
    assert messages == stream.messages
    assert stats.crc_failures == 0 and stats.bytes_skipped == 0
    assert len(stream.readings) == 40 * len(NODE_IDS)
    times = [t for t, _ in stream.chunks]
    assert times == sorted(times)
