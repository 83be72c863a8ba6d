"""The coordinator <-> CCU serial protocol, CCU side (spec: docs/protocol.md).

A frame on the wire is the COBS encoding of
``[u8 protocol_version][u8 msg_type][body][u16 CRC-16/CCITT-FALSE, little-endian]``
followed by one 0x00 delimiter. The CRC covers version, type and body.

`FrameDecoder` turns an arbitrary byte stream (chunked any way a USB driver
likes, starting anywhere, with garbage or damaged bytes in it) into messages,
and counts everything it had to throw away. It never yields a frame whose CRC
does not match, and after any damage it is back in step at the next 0x00.
The firmware's C++ codec (firmware/lib/rssilink) implements the same spec; the
two share golden vectors in tests/vectors/.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from host.link.messages import (
    DELIMITER,
    FLAG_ASSOCIATED,
    FLAG_BOOT,
    FLAG_CHANGED,
    FLAG_LATE,
    FLAG_RSSI_FAILED,
    HEADING_AT_REST,
    HEADING_CALIBRATED,
    HEADING_CENTIDEGREES,
    HEADING_FAULT,
    HEADING_SATURATED,
    HELLO_REASON_BOOT,
    HELLO_REASON_CHANNEL,
    HELLO_REASON_REQUEST,
    MAX_BODY,
    MAX_DECODED,
    MAX_ENCODED,
    MAX_NODES,
    MSG_HEADING,
    MSG_HEALTH,
    MSG_HELLO,
    MSG_HELLO_REQUEST,
    MSG_READING,
    MSG_STATUS,
    PROTOCOL_VERSION,
    ROLE_BYTES,
    ROLE_CODES,
    RSSI_FAILURE_VALUE,
    RSSI_MAX_DBM,
    RSSI_MIN_DBM,
    TYPE_NAMES,
    Heading,
    Health,
    Hello,
    HelloRequest,
    Message,
    NodeCounters,
    ProtocolError,
    Reading,
    Status,
)

# The wire format's one import for the rest of the host: the messages and constants
# (host.link.messages) and the codec below.
__all__ = [
    "DELIMITER", "DecoderStats", "FLAG_ASSOCIATED", "FLAG_BOOT", "FLAG_CHANGED",
    "FLAG_LATE", "FLAG_RSSI_FAILED", "FrameDecoder", "HEADING_AT_REST",
    "HEADING_CALIBRATED", "HEADING_CENTIDEGREES", "HEADING_FAULT", "HEADING_SATURATED",
    "HELLO_REASON_BOOT", "HELLO_REASON_CHANNEL", "HELLO_REASON_REQUEST", "Heading",
    "Health", "Hello", "HelloRequest", "MAX_BODY", "MAX_DECODED", "MAX_ENCODED",
    "MAX_NODES", "MSG_HEADING", "MSG_HEALTH", "MSG_HELLO", "MSG_HELLO_REQUEST",
    "MSG_READING", "MSG_STATUS", "Message", "NodeCounters", "PROTOCOL_VERSION",
    "ProtocolError", "ROLE_BYTES", "ROLE_CODES", "RSSI_FAILURE_VALUE", "RSSI_MAX_DBM",
    "RSSI_MIN_DBM", "Reading", "Status", "TYPE_NAMES", "cobs_decode", "cobs_encode",
    "crc16_ccitt_false", "decode_all", "encode_body", "encode_frame", "encode_payload",
]

_READING = struct.Struct("<BBHIbBI")
_HELLO = struct.Struct("<BBBBBB6sII")
_STATUS_HEAD = struct.Struct("<IBIIIB")
_HEALTH = struct.Struct("<11I")
_HEADING = struct.Struct("<BHIHBI")
_STATUS_NODE = struct.Struct("<BIIIII")




@dataclass
class DecoderStats:
    """What a FrameDecoder has seen so far. Every discarded byte is counted somewhere."""

    frames_ok: int = 0
    crc_failures: int = 0  # frames damaged in transit (CRC mismatch or broken COBS)
    malformed: int = 0  # good CRC but impossible content, runts (<4 bytes), oversize
    unknown_type: int = 0  # good CRC, known version, unknown message type
    version_mismatch: int = 0  # good CRC, other protocol version
    bytes_fed: int = 0
    bytes_skipped: int = 0  # bytes of rejected frames plus unsynchronised leading bytes
    per_type: dict[str, int] = field(default_factory=dict)
    readings_per_node: dict[int, int] = field(default_factory=dict)
    seq_gaps: dict[int, int] = field(default_factory=dict)  # missing sequence numbers per node
    seq_duplicates: dict[int, int] = field(default_factory=dict)
    seq_restarts: dict[int, int] = field(default_factory=dict)  # boots / backward jumps

    @property
    def frames_rejected(self) -> int:
        return self.crc_failures + self.malformed + self.unknown_type + self.version_mismatch


# --- CRC and COBS ---------------------------------------------------------------------


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.

    binascii's CRC-CCITT is this very CRC when seeded with 0xFFFF, and runs in C:
    at a thousand frames per 50 ms tick a Python loop over the bytes costs
    milliseconds."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode `data` (the result holds no 0x00; the delimiter is not added)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Decode one COBS block (no delimiter inside); None if its structure is broken.

    A code byte that points past the end of the block can only come from damage
    (even when the bytes left would decode to the original frame), so it is
    rejected like a CRC mismatch.
    """
    n = len(data)
    if n < 255 and 255 not in data:
        # Short block, the usual case: every code byte but the first stands where
        # a zero was, so zero them in place instead of copying block by block.
        out = bytearray(data)
        i = 0
        while i < n:
            code = out[i]
            if code == 0 or i + code > n:
                return None
            out[i] = 0
            i += code
        return bytes(out[1:])
    return _cobs_decode_blocks(data)


def _cobs_decode_blocks(data: bytes) -> bytes | None:
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        out += data[i + 1 : i + code]
        i += code
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


# --- encoding --------------------------------------------------------------------------


def _mac_bytes(mac: str) -> bytes:
    parts = mac.split(":")
    if len(parts) != 6:
        raise ProtocolError(f"MAC {mac!r} is not six colon-separated hex bytes")
    try:
        return bytes(int(p, 16) for p in parts)
    except ValueError as exc:
        raise ProtocolError(f"MAC {mac!r} is not six colon-separated hex bytes") from exc


def encode_body(msg: Message) -> bytes:
    """The body bytes of a message (without version, type and CRC)."""
    try:
        if isinstance(msg, Reading):
            if msg.role not in ROLE_BYTES:
                raise ProtocolError(f"role {msg.role!r} is not one of {sorted(ROLE_BYTES)}")
            return _READING.pack(msg.node_id, ROLE_BYTES[msg.role], msg.seq, msg.node_ms,
                                 msg.rssi_dbm, msg.flags, msg.coord_ms)
        if isinstance(msg, Hello):
            return _HELLO.pack(msg.fw_major, msg.fw_minor, msg.fw_patch, msg.protocol_version,
                               msg.channel, msg.reason, _mac_bytes(msg.mac), msg.coord_ms,
                               msg.baud)
        if isinstance(msg, Status):
            if len(msg.nodes) > MAX_NODES:
                raise ProtocolError(f"STATUS holds at most {MAX_NODES} nodes")
            head = _STATUS_HEAD.pack(msg.coord_ms, msg.channel, msg.ring_overflows,
                                     msg.serial_overflows, msg.rejected, len(msg.nodes))
            return head + b"".join(
                _STATUS_NODE.pack(n.node_id, n.received, n.forwarded, n.dropped, n.duplicates,
                                  n.missed) for n in msg.nodes)
        if isinstance(msg, Health):
            return _HEALTH.pack(msg.coord_ms, msg.faults, msg.unknown_mac, msg.malformed,
                                msg.bad_tag, msg.replayed, msg.stale, msg.unconfirmed_dropped,
                                msg.challenges_sent, msg.confirms_accepted,
                                msg.hello_requests_deferred)
        if isinstance(msg, Heading):
            if not 0 <= msg.heading_cdeg < HEADING_CENTIDEGREES:
                raise ProtocolError(f"heading {msg.heading_cdeg} cdeg is not in 0..35999")
            return _HEADING.pack(msg.node_id, msg.seq, msg.node_ms, msg.heading_cdeg,
                                 msg.flags, msg.coord_ms)
        if isinstance(msg, HelloRequest):
            return b""
    except struct.error as exc:
        raise ProtocolError(f"{type(msg).__name__}: field out of range ({exc})") from exc
    raise ProtocolError(f"not a protocol message: {msg!r}")


def encode_payload(msg: Message, version: int = PROTOCOL_VERSION) -> bytes:
    """The decoded frame: version, type, body and CRC (before COBS)."""
    head = bytes((version, msg.TYPE)) + encode_body(msg)
    return head + struct.pack("<H", crc16_ccitt_false(head))


def encode_frame(msg: Message) -> bytes:
    """The bytes the coordinator puts on the wire for `msg`, delimiter included."""
    return cobs_encode(encode_payload(msg)) + b"\x00"


# --- decoding --------------------------------------------------------------------------


class _Malformed(Exception):
    pass


def _decode_reading(body: bytes) -> Reading:
    if len(body) != _READING.size:
        raise _Malformed
    node_id, role, seq, node_ms, rssi, flags, coord_ms = _READING.unpack(body)
    if role not in ROLE_CODES:
        raise _Malformed
    return Reading(node_id, ROLE_CODES[role], seq, node_ms, rssi, flags, coord_ms)


def _decode_hello(body: bytes) -> Hello:
    if len(body) != _HELLO.size:
        raise _Malformed
    major, minor, patch, proto, channel, reason, mac, coord_ms, baud = _HELLO.unpack(body)
    return Hello(major, minor, patch, proto, channel, ":".join(f"{b:02x}" for b in mac),
                 coord_ms, baud, reason)


def _decode_status(body: bytes) -> Status:
    if len(body) < _STATUS_HEAD.size:
        raise _Malformed
    coord_ms, channel, ring, serial, rejected, count = _STATUS_HEAD.unpack_from(body)
    if count > MAX_NODES or len(body) != _STATUS_HEAD.size + count * _STATUS_NODE.size:
        raise _Malformed
    nodes = tuple(
        NodeCounters(*_STATUS_NODE.unpack_from(body, _STATUS_HEAD.size + i * _STATUS_NODE.size))
        for i in range(count))
    return Status(coord_ms, channel, ring, serial, rejected, nodes)


def _decode_health(body: bytes) -> Health:
    if len(body) != _HEALTH.size:
        raise _Malformed
    return Health(*_HEALTH.unpack(body))


def _decode_heading(body: bytes) -> Heading:
    if len(body) != _HEADING.size:
        raise _Malformed
    msg = Heading(*_HEADING.unpack(body))
    if msg.heading_cdeg >= HEADING_CENTIDEGREES:
        raise _Malformed
    return msg


def _decode_hello_request(body: bytes) -> HelloRequest:
    if body:
        raise _Malformed
    return HelloRequest()


_BODY_DECODERS: dict[int, Callable[[bytes], Message]] = {
    MSG_READING: _decode_reading,
    MSG_HELLO: _decode_hello,
    MSG_STATUS: _decode_status,
    MSG_HEALTH: _decode_health,
    MSG_HEADING: _decode_heading,
    MSG_HELLO_REQUEST: _decode_hello_request,
}


class FrameDecoder:
    """Incremental decoder: feed it bytes as they arrive, get whole messages back.

    `start_synced=True` (default) treats the first byte fed as the start of a
    frame, right for a stream captured from the coordinator's boot. Pass False
    when opening a port mid-stream: bytes before the first 0x00 are then
    skipped (counted in bytes_skipped) instead of reported as a CRC failure.
    """

    def __init__(self, start_synced: bool = True) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._synced = start_synced
        self._overflowed = False  # current frame exceeded MAX_ENCODED: discard until 0x00
        self._last_sample: dict[int, tuple[int, int]] = {}  # node -> (seq, node_ms)

    def feed(self, data: bytes) -> list[Message]:
        self.stats.bytes_fed += len(data)
        pieces = data.split(b"\x00")
        if len(pieces) == 1:  # no delimiter: the frame in progress goes on
            self._append(data)
            return []
        # The first piece ends the frame in progress, the last starts the next one, and
        # every piece between is a whole frame already (the bulk at high rates).
        self._append(pieces[0])
        first = self._finish_frame()
        messages = [] if first is None else [first]
        for frame in pieces[1:-1]:
            if len(frame) > MAX_ENCODED:
                self.stats.malformed += 1
                self.stats.bytes_skipped += len(frame)
                continue
            msg = self._frame_message(frame)
            if msg is not None:
                messages.append(msg)
        self._append(pieces[-1])
        return messages

    def _append(self, chunk: bytes) -> None:
        if not chunk:
            return
        if not self._synced or self._overflowed:
            self.stats.bytes_skipped += len(chunk)
            return
        self._buf += chunk
        if len(self._buf) > MAX_ENCODED:
            self.stats.malformed += 1
            self.stats.bytes_skipped += len(self._buf)
            self._buf.clear()
            self._overflowed = True

    def _finish_frame(self) -> Message | None:
        """Called at each delimiter: decode what was collected since the last one."""
        frame = bytes(self._buf)
        self._buf.clear()
        if not self._synced or self._overflowed:
            self._synced, self._overflowed = True, False
            return None
        return self._frame_message(frame)

    def _frame_message(self, frame: bytes) -> Message | None:
        """One whole frame between delimiters, COBS-encoded; None if it is rejected."""
        if not frame:
            return None  # back-to-back delimiters are legal padding
        payload = cobs_decode(frame)
        if payload is None:  # broken COBS structure: damage, counted with CRC failures
            self.stats.crc_failures += 1
            self.stats.bytes_skipped += len(frame)
            return None
        msg = self._decode(payload)
        if msg is None:
            self.stats.bytes_skipped += len(frame)
        return msg

    def _decode(self, payload: bytes) -> Message | None:
        st = self.stats
        if len(payload) < 4:
            st.malformed += 1
            return None
        if crc16_ccitt_false(payload[:-2]) != int.from_bytes(payload[-2:], "little"):
            st.crc_failures += 1
            return None
        version, msg_type, body = payload[0], payload[1], payload[2:-2]
        if version != PROTOCOL_VERSION:
            st.version_mismatch += 1
            return None
        decode_body = _BODY_DECODERS.get(msg_type)
        if decode_body is None:
            st.unknown_type += 1
            return None
        try:
            msg = decode_body(body)
        except _Malformed:
            st.malformed += 1
            return None
        st.frames_ok += 1
        name = TYPE_NAMES[msg_type]
        st.per_type[name] = st.per_type.get(name, 0) + 1
        if isinstance(msg, Reading):
            self._track_sequence(msg)
        return msg

    def _track_sequence(self, r: Reading) -> None:
        st = self.stats
        node, sample = r.node_id, (r.seq, r.node_ms)
        last = self._last_sample.get(node)
        self._last_sample[node] = sample
        if last is None:  # first reading of this node
            st.readings_per_node[node] = 1
            st.seq_gaps.setdefault(node, 0)
            return
        st.readings_per_node[node] += 1
        if last == sample:  # the same sample again
            st.seq_duplicates[node] = st.seq_duplicates.get(node, 0) + 1
            return
        missing = (sample[0] - last[0] - 1) & 0xFFFF
        if r.boot or missing >= 0x8000:  # a reboot (seq restarted at BOOT, or went back)
            st.seq_restarts[node] = st.seq_restarts.get(node, 0) + 1
        elif missing:
            st.seq_gaps[node] += missing


def decode_all(data: bytes, start_synced: bool = True) -> tuple[list[Message], DecoderStats]:
    """Decode a whole capture at once (tests, `host.collect dump`)."""
    decoder = FrameDecoder(start_synced=start_synced)
    messages = decoder.feed(data)
    return messages, decoder.stats
