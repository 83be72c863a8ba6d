"""Where the MQTT outputs go: the broker URL (mqtt:// or mqtts://, credentials, TLS
files), the site name, the flags every tool that talks to a broker shares, and the
password from a file or the environment rather than the command line. host.runtime.mqtt
publishes to what this parses, and re-exports it."""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from urllib.parse import unquote, urlsplit

from host.core.errors import WifiDistanceError
from host.core.limits import RATE_MAX_HZ, RATE_MIN_HZ

_SITE_RE = re.compile(r"[A-Za-z0-9_.-]{1,64}\Z")  # \Z: "$" would let "lab\n" through
PASSWORD_ENV = "WIFI_DISTANCE_MQTT_PASSWORD"
ROOMS = "rooms"  # wifi-distance/rooms/...: the room-presence topics, not a site name


class MqttError(WifiDistanceError, ValueError):
    """A broker URL, site name or TLS file that cannot be used (one line)."""


@dataclass(frozen=True)
class BrokerSettings:
    host: str
    port: int
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    tls: bool = False
    ca_file: Path | None = None
    cert_file: Path | None = None
    key_file: Path | None = None
    insecure: bool = False

    @property
    def where(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"


def redact(url: str) -> str:
    """The URL as it may be shown: any password in it replaced by ***."""
    scheme, sep, rest = url.partition("://")
    if not sep:
        scheme, rest = "", url
    netloc, slash, tail = rest.partition("/")
    user, at, hostport = netloc.rpartition("@")
    if at and ":" in user:
        netloc = f"{user.split(':', 1)[0]}:***@{hostport}"
    return f"{scheme}{sep}{netloc}{slash}{tail}"


def parse_broker_url(url: str, ca_file: Path | None = None, cert_file: Path | None = None,
                     key_file: Path | None = None, insecure: bool = False) -> BrokerSettings:
    """mqtt://[user[:pass]@]HOST[:PORT] (1883) or mqtts://... (TLS, 8883).

    No error shows the password: the URL is quoted with it replaced by ***."""
    shown = redact(url)
    try:
        parts = urlsplit(url)
        hostname = parts.hostname
    except ValueError:  # e.g. an unbalanced '[' in the host
        parts, hostname = None, None
    if parts is None or parts.scheme not in ("mqtt", "mqtts") or not hostname:
        raise MqttError(f"--mqtt {shown!r}: expected mqtt://[user:pass@]HOST[:PORT] "
                        "or mqtts://...")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise MqttError(f"--mqtt {shown!r}: a broker URL has no path, query or fragment")
    try:
        port = parts.port
    except ValueError:
        port = -1
    if port is not None and not 1 <= port <= 65535:
        raise MqttError(f"--mqtt {shown!r}: the port is not a number in 1-65535")
    tls = parts.scheme == "mqtts" or any(f is not None for f in (ca_file, cert_file))
    for name, path in (("--mqtt-ca", ca_file), ("--mqtt-cert", cert_file),
                       ("--mqtt-key", key_file)):
        if path is not None and not path.is_file():
            raise MqttError(f"{path}: no such file ({name})")
    password = unquote(parts.password) if parts.password is not None else None
    return BrokerSettings(hostname, port or (8883 if tls else 1883),
                          unquote(parts.username) if parts.username else None, password,
                          tls, ca_file, cert_file, key_file, insecure)


def unreachable_hint(settings: BrokerSettings) -> str:
    """The next step when no broker answers at the address given."""
    return (f"check the host and port, or start a broker: `mosquitto -p {settings.port}` "
            "(Debian: apt-get install mosquitto)")


def site_ok(site: str) -> bool:
    return _SITE_RE.match(site) is not None and site != ROOMS


def check_site(site: str) -> str:
    if site == ROOMS:
        raise MqttError(f"--site {site!r}: that name is taken by the room-presence topics "
                        f"(wifi-distance/{ROOMS}/...); choose another")
    if not site_ok(site):
        raise MqttError(f"--site {site!r}: use 1-64 letters, digits, '_', '-' or '.' (it is "
                        "part of MQTT topics and Home Assistant ids)")
    return site


def add_broker_arguments(p: argparse.ArgumentParser, required: bool = False) -> None:
    """--mqtt URL and its TLS options (host.infer and host.dashboard)."""
    g = p.add_argument_group("MQTT")
    g.add_argument("--mqtt", metavar="URL", required=required,
                   help="broker, mqtt://[USER@]HOST[:PORT] (mqtts:// for TLS); a password "
                        "in the URL works but every local user sees it in `ps`")
    g.add_argument("--mqtt-password-file", type=Path, metavar="FILE",
                   help=f"the broker password, the file's first line (else ${PASSWORD_ENV}"
                        ", else the URL's)")
    g.add_argument("--mqtt-ca", type=Path, metavar="FILE",
                   help="CA certificate(s) to verify the broker (implies TLS)")
    g.add_argument("--mqtt-cert", type=Path, metavar="FILE",
                   help="client certificate for TLS client authentication")
    g.add_argument("--mqtt-key", type=Path, metavar="FILE", help="the client certificate's key")
    g.add_argument("--mqtt-insecure", action="store_true",
                   help="TLS without checking the broker's host name (test setups only)")


def broker_from_args(args: argparse.Namespace,
                     note: Callable[[str], None] | None = None) -> BrokerSettings:
    """The broker from --mqtt and its options; the password from --mqtt-password-file,
    else $WIFI_DISTANCE_MQTT_PASSWORD, else the URL (warned about through `note`)."""
    settings = parse_broker_url(args.mqtt, args.mqtt_ca, args.mqtt_cert, args.mqtt_key,
                                args.mqtt_insecure)
    password = _password_from(getattr(args, "mqtt_password_file", None))
    if password is None:
        if settings.password is not None and note is not None:
            note(f"MQTT: the password in --mqtt is visible to every local user (ps); use "
                 f"--mqtt-password-file FILE or ${PASSWORD_ENV}")
        return settings
    if settings.username is None:
        raise MqttError(f"--mqtt {redact(args.mqtt)!r}: a password needs a user name "
                        "(mqtt://USER@HOST)")
    return replace(settings, password=password)


def _password_from(path: Path | None) -> str | None:
    if path is None:
        return os.environ.get(PASSWORD_ENV) or None
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise MqttError(f"{path}: cannot read the password file ({reason})") from None
    if not lines or not lines[0]:
        raise MqttError(f"{path}: the password file's first line is empty")
    return lines[0]


def check_rate(rate_hz: float, flag: str = "--mqtt-rate") -> float:
    """A message rate in [RATE_MIN_HZ, RATE_MAX_HZ]: 1e-300 or inf sizes nothing."""
    if not RATE_MIN_HZ <= rate_hz <= RATE_MAX_HZ:  # NaN fails too
        raise MqttError(f"{flag} {rate_hz!r}: use {RATE_MIN_HZ:g} to {RATE_MAX_HZ:g} "
                        "messages a second")
    return rate_hz
