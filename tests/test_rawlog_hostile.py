"""raw.bin as a hostile user would write it: forged headers (CRC-valid, claiming lengths
past the end or chained to each other) cost bounded work, a mid-file record claiming
to run past the end is damage rather than a torn tail, and times out of range are
repaired, never used to size anything."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest

from host.link.rawlog import (
    KIND_SERIAL,
    MAGIC,
    MAX_PAYLOAD,
    RECORD_MARK,
    RESYNC_CRC_FLOOR,
    RESYNC_CRC_PER_BYTE,
    encode_record,
    read_raw_log,
)

GOOD = [encode_record(0.1 * i, KIND_SERIAL, b"frame %03d" % i) for i in range(200)]


def _header(length: int, t_s: float = 1.0) -> bytes:
    """A CRC-valid header (no payload) claiming `length` bytes."""
    head = RECORD_MARK + struct.pack("<IdB", length, t_s, KIND_SERIAL)
    return head + struct.pack("<I", zlib.crc32(head))


def _chain(count: int, claim: int) -> bytes:
    """`count` forged headers, each claiming a payload that ends exactly on another's mark
    (so every one passes the cheap checks and costs a CRC of `claim` bytes)."""
    step = len(_header(0))
    assert (claim + 25) % step == 0
    return b"".join(_header(claim) for _ in range(count))


CASES = {  # name: (file body after the magic, records read, torn tail bytes, skip reasons)
    "clean": (b"".join(GOOD), 200, 0, []),
    "torn tail": (b"".join(GOOD) + GOOD[0][:30], 200, 30, []),
    "a header cut short at the end": (b"".join(GOOD) + GOOD[0][:10], 200, 10, []),
    "mid-file claim of 1 MiB": (b"".join(GOOD[:100]) + _header(1 << 20) + b"".join(GOOD[100:]),
                                200, 0, ["length 1048576 too large"]),
    "mid-file claim past the end": (b"".join(GOOD[:100]) + _header(MAX_PAYLOAD - 1)
                                    + b"".join(GOOD[100:]), 200, 0,
                                    [f"length {MAX_PAYLOAD - 1} runs past the end of the file"]),
    "claim past the end, then a torn tail": (
        b"".join(GOOD[:100]) + _header(MAX_PAYLOAD - 1) + b"".join(GOOD[100:]) + GOOD[0][:30],
        200, 30, [f"length {MAX_PAYLOAD - 1} runs past the end of the file"]),
    "40 000 headers claiming 15 MiB": (b"".join(GOOD[:10]) + _header(15 << 20) * 40_000
                                       + b"".join(GOOD[10:]), 200, 0,
                                       ["length 15728640 too large"]),
    "a chain of forged headers": (b"".join(GOOD[:10]) + _chain(30_000, 21 * 3000 - 25)
                                  + b"".join(GOOD[10:]), 200, 0, ["payload CRC mismatch"]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_raw_log(tmp_path: Path, name: str) -> None:
    body, records, torn, reasons = CASES[name]
    path = tmp_path / "raw.bin"
    path.write_bytes(MAGIC + body)
    contents = read_raw_log(path)
    assert [r.payload for r in contents.records] == [b"frame %03d" % i for i in range(records)]
    assert contents.ignored_trailing_bytes == torn
    assert [s.reason for s in contents.skips] == reasons
    assert contents.resync_crc_bytes <= RESYNC_CRC_FLOOR + RESYNC_CRC_PER_BYTE * len(body) + 8


def test_a_time_past_a_session_span_is_repaired(tmp_path: Path) -> None:
    path = tmp_path / "raw.bin"
    path.write_bytes(MAGIC + GOOD[0] + encode_record(9e6, KIND_SERIAL, b"late") + GOOD[1])
    contents = read_raw_log(path)
    assert [r.t_s for r in contents.records] == [0.0, 0.0, 0.1]
    assert "time 9000000.0 out of range" in contents.time_repairs[0]
