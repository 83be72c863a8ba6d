"""The Python codec of the serial protocol (docs/protocol.md): round trips,
every corruption and truncation rejected, resynchronisation, sequence tracking."""

from __future__ import annotations

import pytest

from host.link.protocol import (
    FLAG_ASSOCIATED,
    FLAG_BOOT,
    FLAG_CHANGED,
    HEADING_CALIBRATED,
    HEADING_FAULT,
    MAX_ENCODED,
    MAX_NODES,
    FrameDecoder,
    Heading,
    Hello,
    HelloRequest,
    NodeCounters,
    ProtocolError,
    Reading,
    Status,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    decode_all,
    encode_frame,
    encode_payload,
)

READING = Reading(3, "reference", 65535, 123456789, -57, FLAG_ASSOCIATED | FLAG_CHANGED, 42)
HELLO = Hello(1, 2, 3, 1, 11, "02:52:53:53:49:fe", 0xDEADBEEF, 115200, 1)
STATUS = Status(0xFFFFFFFF, 13, 1, 1 << 24, 255, tuple(
    NodeCounters(i, 0xFFFFFFFF, 1 << 31, i, 0, 0x00FF00FF) for i in range(MAX_NODES)))
HEADING = Heading(0, 4121, 206350, 35999, HEADING_CALIBRATED, 202011)
MESSAGES = [READING, HELLO, STATUS, HEADING, HelloRequest()]


def reading(node_id: int, seq: int, flags: int = FLAG_ASSOCIATED) -> Reading:
    return Reading(node_id, "target", seq, seq * 50, -60, flags, seq * 50 + 3)


def test_crc_check_value() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1


@pytest.mark.parametrize("length", [0, 1, 253, 254, 255, 600])
def test_cobs_round_trip(length: int) -> None:
    for data in (bytes(length), bytes((i % 255) + 1 for i in range(length)),
                 bytes(i % 7 for i in range(length))):
        encoded = cobs_encode(data)
        assert 0 not in encoded
        assert cobs_decode(encoded) == data


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip(msg) -> None:
    decoder = FrameDecoder()
    assert decoder.feed(encode_frame(msg)) == [msg]
    assert decoder.stats.frames_ok == 1 and decoder.stats.bytes_skipped == 0


def test_reading_properties() -> None:
    assert READING.associated and READING.changed and READING.valid and not READING.boot


def test_heading_properties_and_range() -> None:
    assert HEADING.heading_deg == 359.99 and HEADING.usable
    assert not Heading(0, 1, 2, 100, HEADING_CALIBRATED | HEADING_FAULT, 3).usable
    assert not Heading(0, 1, 2, 100, 0, 3).usable  # not calibrated yet
    with pytest.raises(ProtocolError):
        encode_frame(Heading(0, 1, 2, 36000, HEADING_CALIBRATED, 3))


def test_max_size_frame_fits_limit() -> None:
    assert len(encode_frame(STATUS)) - 1 <= MAX_ENCODED


def test_encoder_rejects_out_of_range_fields() -> None:
    with pytest.raises(ProtocolError):
        encode_frame(Reading(300, "target", 0, 0, -50, 0, 0))
    with pytest.raises(ProtocolError):
        encode_frame(Reading(1, "robot", 0, 0, -50, 0, 0))
    with pytest.raises(ProtocolError):
        encode_frame(Status(0, 1, 0, 0, 0, tuple(NodeCounters(i, 0, 0, 0, 0, 0)
                                                 for i in range(MAX_NODES + 1))))


@pytest.mark.slow
@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_single_byte_corruption_is_rejected(msg) -> None:
    good = encode_frame(msg)
    for pos in range(len(good) - 1):  # the delimiter stays
        for delta in range(1, 256):
            bad = bytearray(good)
            bad[pos] ^= delta
            decoder = FrameDecoder()
            assert decoder.feed(bytes(bad)) == []
            if bad[pos] != 0:
                assert decoder.stats.crc_failures == 1
            assert decoder.feed(good) == [msg]  # the next frame survives


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_truncation_is_rejected(msg) -> None:
    good = encode_frame(msg)
    for keep in range(1, len(good) - 1):
        decoder = FrameDecoder()
        assert decoder.feed(good[:keep] + b"\x00") == []
        assert decoder.stats.crc_failures + decoder.stats.malformed == 1
        assert decoder.stats.bytes_skipped == keep
        assert decoder.feed(good) == [msg]


def test_resync_after_garbage_and_any_chunking() -> None:
    stream = b"\x13\x37garbage\x00\xff\xfe" + encode_frame(READING) + encode_frame(HELLO)
    whole, stats = decode_all(stream)
    assert whole == [HELLO]  # the reading had garbage glued to its front: rejected
    assert stats.crc_failures == 2  # "\x13\x37garbage" and "\xff\xfe"+reading glued together
    for size in (1, 2, 3, 7):
        decoder = FrameDecoder()
        got = [m for i in range(0, len(stream), size) for m in decoder.feed(stream[i:i + size])]
        assert got == whole and decoder.stats == stats


def test_start_unsynced_skips_leading_partial_frame() -> None:
    frame = encode_frame(READING)
    decoder = FrameDecoder(start_synced=False)
    assert decoder.feed(frame[5:] + frame) == [READING]
    assert decoder.stats.crc_failures == 0 and decoder.stats.bytes_skipped == len(frame) - 6


def test_oversize_frame_skipped_to_next_delimiter() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(b"\x41" * 1000 + b"\x00" + encode_frame(READING)) == [READING]
    assert decoder.stats.malformed == 1 and decoder.stats.bytes_skipped == 1000


def test_version_type_and_length_errors_counted_separately() -> None:
    def frame_of(payload: bytes) -> bytes:
        body = payload + crc16_ccitt_false(payload).to_bytes(2, "little")
        return cobs_encode(body) + b"\x00"

    stream = (cobs_encode(encode_payload(READING, version=2)) + b"\x00"
              + frame_of(b"\x01\x7f") + frame_of(b"\x01\x01\x00") + frame_of(b"\x01"))
    messages, stats = decode_all(stream)
    assert messages == []
    # a READING with a 1-byte body (good CRC) and a 3-byte runt are both malformed
    assert (stats.version_mismatch, stats.unknown_type, stats.malformed) == (1, 1, 2)
    assert stats.crc_failures == 0 and stats.frames_rejected == 4


def test_sequence_gaps_with_wraparound() -> None:
    decoder = FrameDecoder()
    seqs = [65533, 65534, 65535, 0, 1, 3, 3, 10]
    for s in seqs:
        decoder.feed(encode_frame(reading(0, s)))
    assert decoder.stats.seq_gaps[0] == 1 + 6  # 2 and 4..9
    assert decoder.stats.seq_duplicates[0] == 1
    decoder.feed(encode_frame(reading(0, 0, FLAG_ASSOCIATED | FLAG_BOOT)))  # reboot
    decoder.feed(encode_frame(reading(0, 1)))
    assert decoder.stats.seq_restarts[0] == 1 and decoder.stats.seq_gaps[0] == 7
    assert decoder.stats.readings_per_node[0] == len(seqs) + 2
