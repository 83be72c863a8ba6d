"""`pio device monitor -e coordinator` filter: print the coordinator's binary
frames as one readable line each (decoded by host/protocol.py).

platformio.ini selects it (monitor_filters = rssilink) with
monitor_encoding = latin-1, so every byte reaches the filter unchanged.
"""

import sys
from pathlib import Path

try:  # PlatformIO >= 6
    from platformio.public import DeviceMonitorFilterBase
except ImportError:  # PlatformIO 5
    from platformio.commands.device import DeviceMonitorFilter as DeviceMonitorFilterBase

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root
try:  # the host package's layered layout
    from host.link.protocol import FrameDecoder, Hello, Reading, Status  # noqa: E402
except ImportError:  # before host/ moved into layers
    from host.protocol import FrameDecoder, Hello, Reading, Status  # noqa: E402


def describe(msg) -> str:
    if isinstance(msg, Reading):
        flags = "".join(name for name, on in (("A", msg.associated), ("C", msg.changed),
                                              ("F", msg.rssi_failed), ("B", msg.boot),
                                              ("L", msg.late)) if on)
        return (f"READING node={msg.node_id} {msg.role:<9} seq={msg.seq:5d} "
                f"rssi={msg.rssi_dbm:4d} dBm flags={flags or '-'} node_ms={msg.node_ms} "
                f"coord_ms={msg.coord_ms}")
    if isinstance(msg, Hello):
        return (f"HELLO fw={msg.fw_version} protocol={msg.protocol_version} "
                f"channel={msg.channel} mac={msg.mac} baud={msg.baud} reason={msg.reason}")
    if isinstance(msg, Status):
        nodes = " ".join(f"{n.node_id}:{n.forwarded}/{n.received}-{n.missed}m"
                         for n in msg.nodes)
        return (f"STATUS up={msg.coord_ms / 1000:.0f}s channel={msg.channel} "
                f"ring_ovf={msg.ring_overflows} serial_ovf={msg.serial_overflows} "
                f"rejected={msg.rejected} nodes(fwd/rcv-missed) {nodes}")
    return type(msg).__name__


class RssiLink(DeviceMonitorFilterBase):
    NAME = "rssilink"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._decoder = FrameDecoder(start_synced=False)
        self._crc_failures = 0
        self._unknown = 0

    def rx(self, text):
        lines = [describe(m) for m in self._decoder.feed(text.encode("latin-1"))]
        if self._decoder.stats.crc_failures != self._crc_failures:
            self._crc_failures = self._decoder.stats.crc_failures
            lines.append(f"(damaged frames so far: {self._crc_failures})")
        if self._decoder.stats.unknown_type != self._unknown:
            # Firmware 2 sends HEALTH (0x04) after STATUS once it refused a packet
            # or an SDK call failed (docs/protocol.md); a host decoder that
            # predates it counts the frame here.
            self._unknown = self._decoder.stats.unknown_type
            lines.append(f"(HEALTH or other frames this host decoder does not know: "
                         f"{self._unknown})")
        return "".join(line + "\n" for line in lines)
