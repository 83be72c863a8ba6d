"""The serial protocol's messages and constants (spec: docs/protocol.md): the records a
coordinator frame decodes to (READING, HEADING, HELLO, STATUS, HEALTH, HELLO_REQUEST),
their flag bits and the limits both ends share. host.link.protocol puts them on the
wire and takes them off it, and is where the rest of the host imports them from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from host.core.errors import WifiDistanceError
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET

PROTOCOL_VERSION = 1
DELIMITER = 0x00

# Largest decoded frame (version + type + body + CRC). 254 keeps the COBS
# encoding of any frame to one code byte of overhead per 254 bytes.
MAX_DECODED = 254
MAX_BODY = MAX_DECODED - 4
# COBS adds one byte per 254 (here at most 1) plus the leading code byte.
MAX_ENCODED = MAX_DECODED + 2

# Message types (byte 1 of the decoded frame).
MSG_READING = 0x01
MSG_HELLO = 0x02
MSG_STATUS = 0x03
MSG_HEALTH = 0x04  # only once something was refused or an SDK call failed
MSG_HEADING = 0x05  # a gyro node's heading, after its READING (firmware >= 2.1)
MSG_HELLO_REQUEST = 0x10  # CCU -> coordinator

# READING flag bits, set by the node (see docs/protocol.md).
FLAG_ASSOCIATED = 0x01  # station associated with the WAP when sampled
FLAG_CHANGED = 0x02  # RSSI differs from the node's previous sample
FLAG_RSSI_FAILED = 0x04  # WiFi.RSSI() reported failure (31) or no association
FLAG_BOOT = 0x08  # first sample since the node booted: its sequence restarted
FLAG_LATE = 0x10  # the sampler missed one or more 50 ms deadlines before this one
# What an ESP8266 can report as a measurement, dBm. A reading outside is not one,
# whatever its flags (issue 14): +31 is WiFi.RSSI()'s failure value, 0 an unset one,
# and below -100 dBm the chip receives nothing it could measure.
RSSI_MIN_DBM = -100
RSSI_MAX_DBM = -1
RSSI_FAILURE_VALUE = 31

# HEADING flag bits, set by the node's gyro (docs/protocol.md).
HEADING_CALIBRATED = 0x01  # the rate's bias was calibrated at rest: the heading means something
HEADING_AT_REST = 0x02  # the gyro's last judged window was still (its bias was updated)
HEADING_SATURATED = 0x04  # a rate read hit +-250 deg/s since the node's previous reading
HEADING_FAULT = 0x08  # an I2C read failed, or reads were late, since the previous reading
HEADING_CENTIDEGREES = 36000

ROLE_CODES = {0: ROLE_TARGET, 1: ROLE_REFERENCE}
ROLE_BYTES = {name: code for code, name in ROLE_CODES.items()}

HELLO_REASON_BOOT = 0
HELLO_REASON_REQUEST = 1
HELLO_REASON_CHANNEL = 2  # the coordinator moved to the WAP's new channel

# Most nodes a coordinator serves: ESP-NOW's limit of encrypted peers in station mode.
MAX_NODES = 10


class ProtocolError(WifiDistanceError, ValueError):
    """A message that cannot be put on the wire (a field out of range)."""


@dataclass(frozen=True)
class Reading:
    """One RSSI sample of one node, as forwarded by the coordinator."""

    TYPE: ClassVar[int] = MSG_READING

    node_id: int
    role: str  # "target" or "reference"
    seq: int  # node's sample counter, u16, wraps 65535 -> 0, restarts at boot
    node_ms: int  # node's millis() when it read the RSSI, u32
    rssi_dbm: int  # WiFi.RSSI() as read; meaningful only when `valid`
    flags: int
    coord_ms: int  # coordinator's millis() when the ESP-NOW frame arrived, u32

    @property
    def associated(self) -> bool:
        return bool(self.flags & FLAG_ASSOCIATED)

    @property
    def changed(self) -> bool:
        return bool(self.flags & FLAG_CHANGED)

    @property
    def rssi_failed(self) -> bool:
        return bool(self.flags & FLAG_RSSI_FAILED)

    @property
    def boot(self) -> bool:
        return bool(self.flags & FLAG_BOOT)

    @property
    def late(self) -> bool:
        return bool(self.flags & FLAG_LATE)

    @property
    def plausible(self) -> bool:
        """rssi_dbm within what the chip can measure (RSSI_MIN_DBM..RSSI_MAX_DBM): never
        0 or above (+31 is the ESP8266's failure value), never below the sensitivity."""
        return RSSI_MIN_DBM <= self.rssi_dbm <= RSSI_MAX_DBM

    @property
    def valid(self) -> bool:
        """True when rssi_dbm is a real measurement: associated, read succeeded, and a
        plausible value whatever the flags say."""
        return self.associated and not self.rssi_failed and self.plausible


@dataclass(frozen=True)
class Heading:
    """A gyro node's heading, sent right after the READING it came with (the same
    node_id, seq, node_ms and coord_ms). Counter-clockwise from the node's heading when
    its calibration ended: relative, so only differences between headings mean anything."""

    TYPE: ClassVar[int] = MSG_HEADING

    node_id: int
    seq: int
    node_ms: int
    heading_cdeg: int  # 0 .. 35999
    flags: int  # HEADING_*
    coord_ms: int

    @property
    def heading_deg(self) -> float:
        return self.heading_cdeg / 100.0

    @property
    def usable(self) -> bool:
        """Calibrated and without a fault since the node's previous reading."""
        return bool(self.flags & HEADING_CALIBRATED) and not self.flags & HEADING_FAULT


@dataclass(frozen=True)
class Hello:
    """The coordinator introduces itself: at boot and whenever the CCU asks."""

    TYPE: ClassVar[int] = MSG_HELLO

    fw_major: int
    fw_minor: int
    fw_patch: int
    protocol_version: int
    channel: int  # WiFi channel the coordinator (and so ESP-NOW) listens on
    mac: str  # coordinator's station MAC, "aa:bb:cc:dd:ee:ff"
    coord_ms: int
    baud: int
    reason: int = HELLO_REASON_BOOT  # HELLO_REASON_BOOT / _REQUEST / _CHANNEL

    @property
    def fw_version(self) -> str:
        return f"{self.fw_major}.{self.fw_minor}.{self.fw_patch}"


@dataclass(frozen=True)
class NodeCounters:
    """The coordinator's counters for one configured node (inside STATUS)."""

    node_id: int
    received: int  # ESP-NOW frames accepted from this node
    forwarded: int  # READING frames written to serial
    dropped: int  # accepted but not forwarded: the serial transmit queue was full
    duplicates: int  # repeated sequence numbers (not forwarded)
    missed: int  # sequence numbers never received (radio loss seen by the coordinator)


@dataclass(frozen=True)
class Status:
    """The coordinator's health, once a second."""

    TYPE: ClassVar[int] = MSG_STATUS

    coord_ms: int  # uptime
    channel: int
    ring_overflows: int  # ESP-NOW frames lost because the receive ring was full
    serial_overflows: int  # frames not written because the serial TX buffer was full
    rejected: int  # every refused ESP-NOW frame: HEALTH's unknown_mac + malformed + bad_tag
                   # + replayed + stale
    nodes: tuple[NodeCounters, ...] = ()


@dataclass(frozen=True)
class Health:
    """Why frames were refused and which SDK calls failed (docs/protocol.md). The
    coordinator sends it after STATUS once any of these is non-zero."""

    TYPE: ClassVar[int] = MSG_HEALTH

    coord_ms: int
    faults: int  # bit set of failed SDK calls (docs/protocol.md)
    unknown_mac: int  # from a MAC that is not a configured node
    malformed: int  # wrong size or layout
    bad_tag: int  # authentication tag does not verify: a forgery or a damaged packet
    replayed: int  # an old session or a counter not above the last accepted one
    stale: int  # taken too long before it arrived
    unconfirmed_dropped: int  # held for a session that was never confirmed in time
    challenges_sent: int
    confirms_accepted: int
    hello_requests_deferred: int  # HELLO_REQUESTs coalesced by the rate limit


@dataclass(frozen=True)
class HelloRequest:
    """CCU -> coordinator: please send HELLO now."""

    TYPE: ClassVar[int] = MSG_HELLO_REQUEST


Message = Reading | Hello | Status | Health | Heading | HelloRequest

TYPE_NAMES = {
    MSG_READING: "reading",
    MSG_HELLO: "hello",
    MSG_STATUS: "status",
    MSG_HEALTH: "health",
    MSG_HEADING: "heading",
    MSG_HELLO_REQUEST: "hello_request",
}
