"""Opening a serial port and reading what it has, shared by a source and by detection."""

from __future__ import annotations

import errno
import glob

import serial

from host.link.source import Chunk, Clock, LinkError

READ_TIMEOUT_S = 0.05  # how long one read waits, so a stop request is seen quickly


def _is_url(port: str) -> bool:
    return "://" in port


def resolve_port(port: str) -> str:
    """A glob (`/dev/ttyUSB*`) picks its first match; anything else is used as given."""
    if _is_url(port) or not any(c in port for c in "*?["):
        return port
    matches = sorted(glob.glob(port))
    if not matches:
        raise LinkError(f"no serial port matches {port!r}")
    return matches[0]


def open_serial(port: str, baud: int) -> serial.SerialBase:
    try:
        if _is_url(port):
            ser = serial.serial_for_url(port, baudrate=baud, timeout=READ_TIMEOUT_S)
        else:
            ser = serial.Serial(port, baudrate=baud, timeout=READ_TIMEOUT_S)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LinkError(f"cannot open serial port {port}: {_open_failure(exc)}") from exc
    return ser


# why a port would not open, and the next step, by errno (pyserial keeps the OS's)
_OPEN_HINTS = {
    errno.ENOENT: "no such device; is the board plugged in? `--port auto` finds the "
                  "coordinator by itself and lists the serial ports it saw",
    errno.EACCES: "permission denied; add yourself to the dialout group (`sudo usermod "
                  "-aG dialout $USER`, then log in again)",
    errno.EBUSY: "busy: another program (a serial monitor, another host.collect) has it "
                 "open",
}


def _open_failure(exc: BaseException) -> str:
    hint = _OPEN_HINTS.get(getattr(exc, "errno", None) or 0)
    return hint if hint is not None else short_error(exc)


def short_error(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__




def read_chunk(ser: serial.SerialBase, clock: Clock) -> Chunk | None:
    """What the port has now (waiting up to READ_TIMEOUT_S for a first byte), stamped."""
    data = ser.read(1)
    if not data:
        return None
    # Every concrete pyserial port (Serial and the URL handlers) has in_waiting; the
    # stubs put it on none of their bases.
    waiting = ser.in_waiting  # type: ignore[attr-defined]
    if waiting:
        data += ser.read(waiting)
    return Chunk(clock(), bytes(data))
