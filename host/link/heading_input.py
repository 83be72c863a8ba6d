"""A target's heading from wherever it comes: the target board's gyro (HEADING frames),
a robot's own odometry on a JSON-lines file or stream, MQTT (host.runtime.heading_mqtt),
or a recording's camera.csv.

Every source answers one question the same way::

    fix = source.latest(target, now)      # now: the tick's time on the source clock
    heading_deg, age_s, source_name = fix # heading_deg is None when there is none,
                                          # or when it is older than the source's limit

A heading older than `max_age_s` is never handed out as a heading: `fix.stale` says
that one exists but is too old, and `fix.describe()` says so in words. Headings are in
degrees, counter-clockwise, in [0, 360); a gyro's are relative to where it pointed when
its calibration ended, so only their changes mean something.

JSON lines (one object per line; blank lines and lines starting with '#' are skipped)::

    {"t_s": 12.35, "target": 0, "heading_deg": 93.5}

`t_s` is required in a file given with a recording: seconds on the recording's clock
(raw.bin's and camera.csv's). On a live stream (`-`) and on MQTT a heading is stamped
when it arrives; an optional `t_unix` (the measurement's Unix time) makes it older by
however long ago that was. A bad line in a file stops the run before it starts, naming
the file and line; on a live stream it is counted and skipped.
"""

from __future__ import annotations

import bisect
import json
import math
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Protocol

from host.core.camera_file import CameraSample
from host.core.defaults import HEADING_MAX_AGE_S
from host.core.errors import InputError

SOURCE_GYRO = "gyro"  # the target board's MPU-6050 (HEADING frames)
SOURCE_CAMERA = "camera"  # a recording's camera.csv (the marker's or the travel heading)
STDIN = "-"


class HeadingInputError(InputError):
    """A heading record that cannot be used, naming its file and line."""


@dataclass(frozen=True)
class HeadingRecord:
    """One heading of one target at t_s (the tick clock)."""

    t_s: float
    target: int
    heading_deg: float  # [0, 360)


@dataclass(frozen=True)
class HeadingFix:
    """What a source knows of a target's heading at a tick; unpacks as
    (heading_deg, age_s, source)."""

    heading_deg: float | None  # None: none known, or only one older than the limit
    age_s: float  # how old the newest heading is (NaN: none ever)
    source: str  # the source's name ("" when none)
    stale: bool = False  # a heading exists but is older than max_age_s: not used
    max_age_s: float = math.nan

    def __iter__(self) -> Iterator[float | str | None]:
        return iter((self.heading_deg, self.age_s, self.source))

    def describe(self) -> str:
        """One line for the status: used, too old (and so not used), or none."""
        if self.heading_deg is not None:
            shown = round(self.heading_deg, 1) % 360.0  # 359.96 reads 0.0, not 360.0
            return f"heading {shown:.1f} deg from {self.source}, {self.age_s:.2f} s old"
        if self.stale:
            return (f"heading from {self.source} {self.age_s:.2f} s old > limit "
                    f"{self.max_age_s:g} s: not used")
        return "no heading"


NO_FIX = HeadingFix(None, math.nan, "")


class HeadingSource(Protocol):
    """Anything that can say a target's latest heading at a tick."""

    name: str

    def latest(self, target: int, now: float) -> HeadingFix: ...


def judge(name: str, t_s: float | None, heading_deg: float, now: float,
          max_age_s: float) -> HeadingFix:
    """The fix for a newest heading taken at t_s, judged against the limit at `now`."""
    if t_s is None:
        return NO_FIX
    age = max(0.0, round(now - t_s, 6))  # to the microsecond: tick times carry float dust
    if age > max_age_s:
        return HeadingFix(None, age, name, True, max_age_s)
    return HeadingFix(heading_deg, age, name, False, max_age_s)


class HeadingStore:
    """The newest heading per target, put by a reader (a thread, or the tick loop) as
    it arrives and read at every tick. Thread-safe."""

    def __init__(self, name: str, max_age_s: float = HEADING_MAX_AGE_S) -> None:
        if not max_age_s > 0:
            raise ValueError(f"the heading age limit must be positive, got {max_age_s}")
        self.name = name
        self.max_age_s = max_age_s
        self.accepted = 0
        self._latest: dict[int, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def put(self, record: HeadingRecord) -> None:
        with self._lock:
            self.accepted += 1
            old = self._latest.get(record.target)
            if old is None or record.t_s >= old[0]:
                self._latest[record.target] = (record.t_s, record.heading_deg)

    def latest(self, target: int, now: float) -> HeadingFix:
        with self._lock:
            entry = self._latest.get(target)
        if entry is None:
            return NO_FIX
        return judge(self.name, entry[0], entry[1], now, self.max_age_s)


class HeadingTimeline:
    """A whole file of headings on the recording's clock: at each tick, the newest one
    taken at or before it (what a live stream would have delivered by then)."""

    def __init__(self, name: str, records: Iterable[HeadingRecord],
                 max_age_s: float = HEADING_MAX_AGE_S) -> None:
        if not max_age_s > 0:
            raise ValueError(f"the heading age limit must be positive, got {max_age_s}")
        self.name = name
        self.max_age_s = max_age_s
        per_target: dict[int, list[tuple[float, float]]] = {}
        for r in records:
            per_target.setdefault(r.target, []).append((r.t_s, r.heading_deg))
        self._times: dict[int, list[float]] = {}
        self._values: dict[int, list[float]] = {}
        for target, rows in per_target.items():
            rows.sort(key=lambda row: row[0])
            self._times[target] = [t for t, _ in rows]
            self._values[target] = [h for _, h in rows]

    @property
    def targets(self) -> list[int]:
        return sorted(self._times)

    def latest(self, target: int, now: float) -> HeadingFix:
        times = self._times.get(target)
        if not times:
            return NO_FIX
        i = bisect.bisect_right(times, now) - 1
        if i < 0:
            return NO_FIX
        return judge(self.name, times[i], self._values[target][i], now, self.max_age_s)


def camera_headings(samples: Iterable[CameraSample], target: int,
                    max_age_s: float = HEADING_MAX_AGE_S) -> HeadingTimeline:
    """A recording's camera headings as a source for its camera's target: every trusted
    sample with a heading (the marker's, or the direction of travel), on its clock."""
    records = [HeadingRecord(c.t_s, target, c.heading_deg % 360.0) for c in samples
               if c.quality > 0 and math.isfinite(c.heading_deg)]
    return HeadingTimeline(SOURCE_CAMERA, records, max_age_s)


class HeadingSources:
    """Several sources for the same targets, in order of preference: the first with a
    heading within its limit wins. Not the freshest: two sources rarely share a zero (a
    gyro's is where it was calibrated), so mixing them tick by tick would make the
    heading jump. With none usable, the first too-old one is reported (so the status
    can say so)."""

    def __init__(self, sources: Sequence[HeadingSource]) -> None:
        self.sources = list(sources)
        self.name = "+".join(s.name for s in self.sources) or "none"

    def latest(self, target: int, now: float) -> HeadingFix:
        stale = None
        for source in self.sources:
            fix = source.latest(target, now)
            if fix.heading_deg is not None:
                return fix
            if fix.stale and stale is None:
                stale = fix
        return NO_FIX if stale is None else stale


# --- JSON-lines records -----------------------------------------------------------------


def _number(obj: dict, key: str, required: bool) -> float | None:
    value = obj.get(key)
    if value is None:
        if required:
            raise ValueError(f"no {key!r}")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ValueError(f"{key!r} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ParsedLine:
    """One valid JSON-lines heading before it is put on the tick clock."""

    target: int
    heading_deg: float
    t_s: float | None  # the recording's clock (files)
    t_unix: float | None  # the measurement's Unix time (live streams, MQTT)


def parse_heading_object(obj: object, target: int | None = None,
                         need_t_s: bool = False) -> ParsedLine:
    """Validate one decoded JSON value; `target` comes from the MQTT topic when given.
    Raises ValueError with what is wrong (no file or line: the caller adds where)."""
    if not isinstance(obj, dict):
        raise ValueError("expected a JSON object like "
                         '{"t_s": 1.0, "target": 0, "heading_deg": 90.0}')
    if target is None:
        raw = obj.get("target")
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
            raise ValueError(f"'target' must be a node id (an integer >= 0), got {raw!r}")
        target = raw
    heading = _number(obj, "heading_deg", required=True)
    t_s = _number(obj, "t_s", required=need_t_s)
    if t_s is not None and t_s < 0:
        raise ValueError(f"'t_s' must not be negative, got {t_s!r}")
    t_unix = _number(obj, "t_unix", required=False)
    if t_unix is not None and t_unix <= 0:
        raise ValueError(f"'t_unix' must be a Unix time in seconds, got {t_unix!r}")
    assert heading is not None
    return ParsedLine(target, heading % 360.0, t_s, t_unix)


def parse_heading_line(text: str, target: int | None = None,
                       need_t_s: bool = False) -> ParsedLine | None:
    """One line of JSON lines; None for a blank or '#' comment line. Raises ValueError."""
    stripped = text.strip()
    if not stripped or stripped.startswith("#"):
        return None
    try:
        obj = json.loads(stripped)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"not JSON ({exc.msg if isinstance(exc, json.JSONDecodeError) else exc})"
                         ) from None
    return parse_heading_object(obj, target, need_t_s)


def read_heading_file(path: Path | str) -> list[HeadingRecord]:
    """Every heading of a JSON-lines file (t_s on the recording's clock). The first bad
    line raises HeadingInputError naming the file and the line."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HeadingInputError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                                path) from None
    except OSError as exc:
        raise HeadingInputError(f"cannot read ({exc.strerror or exc})", path) from None
    records = []
    for number, line in enumerate(text.splitlines(), start=1):
        try:
            parsed = parse_heading_line(line, need_t_s=True)
        except ValueError as exc:
            raise HeadingInputError(str(exc), path, number) from None
        if parsed is not None:
            assert parsed.t_s is not None
            records.append(HeadingRecord(parsed.t_s, parsed.target, parsed.heading_deg))
    if not records:
        raise HeadingInputError("no heading records (JSON lines with t_s, target, "
                                "heading_deg)", path)
    return records


def arrival_time(parsed: ParsedLine, now_tick: float, now_unix: float) -> float:
    """A live heading on the tick clock: when it arrived, earlier by its stated delay."""
    delay = 0.0 if parsed.t_unix is None else max(0.0, now_unix - parsed.t_unix)
    return now_tick - delay


@dataclass
class LiveCounters:
    """What a live heading input took and refused."""

    accepted: int = 0
    rejected: int = 0
    last_error: str = ""
    errors: list[str] = field(default_factory=list)  # the first few, for the summary


class HeadingStream:
    """JSON lines from a live text stream (stdin, a pipe) on a thread of its own, each
    heading stamped on the tick clock as it arrives and put in a HeadingStore. A bad
    line is counted and skipped: a live run never stops for one."""

    def __init__(self, stream: IO[str], clock: Callable[[], float],
                 max_age_s: float = HEADING_MAX_AGE_S, name: str = "stdin",
                 unix_clock: Callable[[], float] = time.time) -> None:
        self.store = HeadingStore(name, max_age_s)
        self.name = name
        self.counters = LiveCounters()
        self._stream = stream
        self._clock = clock
        self._unix = unix_clock
        self._thread = threading.Thread(target=self._read, name=f"heading-{name}",
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    def latest(self, target: int, now: float) -> HeadingFix:
        return self.store.latest(target, now)

    def feed_line(self, line: str, number: int) -> None:
        try:
            parsed = parse_heading_line(line)
        except ValueError as exc:
            count_rejected(self.counters, f"{self.name}:{number}: {exc}")
            return
        if parsed is None:
            return
        t = arrival_time(parsed, self._clock(), self._unix())
        self.store.put(HeadingRecord(t, parsed.target, parsed.heading_deg))
        self.counters.accepted += 1

    def _read(self) -> None:
        try:
            for number, line in enumerate(self._stream, start=1):
                self.feed_line(line, number)
        except (OSError, ValueError, UnicodeDecodeError) as exc:  # a closed or broken pipe
            count_rejected(self.counters, f"{self.name}: stopped reading ({exc})")

    def summary(self) -> str:
        return live_summary(self.name, self.counters)

    def close(self) -> None:
        """The reader is a daemon thread blocked on the stream; nothing to join."""


def count_rejected(counters: LiveCounters, message: str, keep: int = 3) -> None:
    counters.rejected += 1
    counters.last_error = message
    if len(counters.errors) < keep:
        counters.errors.append(message)


def live_summary(name: str, counters: LiveCounters) -> str:
    text = (f"heading input {name}: {counters.accepted} headings accepted, "
            f"{counters.rejected} rejected")
    if counters.errors:
        text += " (first: " + "; ".join(counters.errors) + ")"
    return text


class HeadingWatch:
    """Per target, whether its heading is used (and from which source), too old or
    absent: a line each time that changes (the status says when a heading stops being
    used, and why, and when another source takes over)."""

    def __init__(self) -> None:
        self._state: dict[int, tuple[str, str]] = {}

    def changes(self, target: int, fix: HeadingFix) -> str | None:
        use = "used" if fix.heading_deg is not None else "stale" if fix.stale else "none"
        state = (use, fix.source)
        before = self._state.get(target)
        self._state[target] = state
        if before == state or (before is None and use == "none"):
            return None
        return f"target {target}: {fix.describe()}"
