"""From session directories to the windows, labels and normalisation the models train on.

The steps follow the paper's preprocessing: the camera distance is median-filtered
(kernel 11, the authors' value) to remove camera glitches, RSSI is z-normalised
with statistics fitted on training windows only, the input is a window of W = 20
ticks × N nodes, and the distance range of the training windows is cut into 30
equal-width bins whose centres are the predicted distances.

Missing RSSI (NaN: a node that has not reported yet) is forward-filled from the
node's previous reading, which is what the coordinator's "latest value" semantics
mean anyway; windows that still hold a NaN (before a node's first report) or whose
label is NaN (camera gap) are dropped, and so are windows across a jump in time of
more than GAP_S (host.core.limits: a stopped recorder). Nothing is invented.

Where a session carries the camera's heading and the configuration uses it
(host.learning.heading), the target's column is corrected for the session's antenna
pattern before the network's input is made, two ways: with the pattern fitted on the
session's camera labels (`rssi_dbm`, what training reads) and with the label-free one
learned causally from a flat start (`label_free_dbm`, what a fold testing on the
session reads: what the live estimator gives the network in a new session).
"""

from __future__ import annotations

import hashlib
import tempfile
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from host.core.defaults import N_BINS, WINDOW_TICKS
from host.core.errors import InputError
from host.core.limits import GAP_S
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET
from host.core.session import Session, SessionError, find_sessions, load_session
from host.estimation.antenna import PatternFit
from host.estimation.heading_term import law_reading
from host.estimation.model_input import ModelInput, in_force, tick_rows
from host.learning.heading import correct_target, heard_times, session_headings

DEFAULT_KERNEL = 11
# A node whose RSSI never changes in training has std 0; dividing by a floor
# keeps its normalised input at 0 instead of inf.
STD_FLOOR_DB = 1e-3
# Rows (window ticks) normalised at a time: 64 Ki rows of float64 are a few MB.
NORMALISE_CHUNK_ROWS = 1 << 16


@dataclass
class SessionSeries:
    """One session's model-ready time series: filled RSSI and filtered distance."""

    name: str
    t_s: np.ndarray  # (T,) seconds
    rssi_dbm: np.ndarray  # (T, N) float32, forward-filled, NaN only before a first report
    distance_m: np.ndarray  # (T,) median-filtered camera distance, NaN in camera gaps
    node_ids: tuple[int, ...]  # column order: the truth target first, then references
    node_roles: tuple[str, ...]
    tick_s: float
    # (T,) True at a tick that brought a new recorded row (a series held at a slower row
    # interval, held_at_row_interval); None: every tick is new.
    fresh: np.ndarray | None = None
    # How the network's windows are made of rssi_dbm (with_model_input), and the level
    # in force at each tick: a window gets its last tick's. Raw dBm by default.
    model_input: ModelInput = field(default_factory=ModelInput)
    level_dbm: np.ndarray | None = None
    # (T,) the camera's heading at each tick (host.learning.heading), None without one;
    # (T,) when the target's reading in force at each tick was received (NaN before it)
    heading_deg: np.ndarray | None = None
    heard_t_s: np.ndarray | None = None
    # With the heading used (with_heading): rssi_dbm's target column is corrected by the
    # pattern fitted with the camera's labels, and this (T, N) is rssi_dbm with it
    # corrected label-free instead, as a held-out session reads it; `pattern` the fit.
    label_free_dbm: np.ndarray | None = None
    pattern: PatternFit | None = None
    # (T,) the target's reading corrected label-free, in dBm as read (before the
    # network's input is made), NaN where no heading is in force: what the path-loss
    # law weighs in a held-out session (host.learning.fold_calibration), as live.
    target_free_dbm: np.ndarray | None = None


@dataclass
class WindowSet:
    """Windows of W ticks, one label each (the filtered distance at the window's last tick)."""

    x_dbm: np.ndarray  # (M, W, N) float32, raw dBm
    y_m: np.ndarray  # (M,) float64
    end_tick: np.ndarray  # (M,) int64, index of the window's last tick in its session
    t_s: np.ndarray  # (M,) session time of the last tick
    session: np.ndarray  # (M,) int64, index into `names`
    names: tuple[str, ...]
    # With the heading used: the same windows with the target corrected label-free (the
    # held-out form; x_dbm holds the labelled one); None without heading.
    x_label_free_dbm: np.ndarray | None = None
    # With the heading used: (M,) the target's label-free corrected reading at each
    # window's last tick (SessionSeries.target_free_dbm), float64; None without heading.
    target_free_dbm: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.y_m)

    @property
    def window(self) -> int:
        return int(self.x_dbm.shape[1])

    @property
    def heading_corrected(self) -> bool:
        """Whether the target's column was corrected for the robot's heading."""
        return self.x_label_free_dbm is not None

    def subset(self, index: np.ndarray, tested: np.ndarray | None = None) -> WindowSet:
        """The windows at `index`; those of the sessions in `tested` (a fold's held-out
        ones) in their label-free form where the heading is used."""
        x = self.x_dbm[index]
        if self.x_label_free_dbm is not None and tested is not None and len(tested):
            held = np.isin(self.session[index], tested)
            x[held] = self.x_label_free_dbm[np.asarray(index)[held]]
        target = None if self.target_free_dbm is None else self.target_free_dbm[index]
        return WindowSet(x, self.y_m[index], self.end_tick[index], self.t_s[index],
                         self.session[index], self.names, target_free_dbm=target)


def load_sessions(data: Path | str) -> list[Session]:
    """Sessions from a session dir, a dir of sessions, or one of the authors' CSV files.

    A CSV is imported on the fly into a temporary directory (kept until exit).
    """
    data = Path(data)
    if not data.exists():
        raise SessionError(f"{data}: no such file or directory")
    if data.is_file():
        if data.suffix.lower() != ".csv":
            raise SessionError(f"{data}: expected a session directory or an authors' CSV file")
        from host.core.sankhe2019 import import_sankhe2019

        out = Path(tempfile.mkdtemp(prefix="sankhe2019-")) / data.stem
        return [load_session(import_sankhe2019(data, out))]
    csvs = sorted(data.glob("*.csv")) if not any(data.rglob("session.json")) else []
    if csvs:
        return [s for c in csvs for s in load_sessions(c)]
    return [load_session(p) for p in find_sessions(data)]


def median_filter(x: np.ndarray, kernel: int = DEFAULT_KERNEL) -> np.ndarray:
    """Centred running median (edges padded with the end values); NaNs stay NaN."""
    if kernel < 1 or kernel % 2 == 0:
        raise InputError(f"median kernel must be odd and positive, got {kernel}")
    if len(x) == 0:
        return x.astype(np.float64)
    half = kernel // 2
    padded = np.pad(x.astype(np.float64), half, mode="edge")
    views = np.lib.stride_tricks.sliding_window_view(padded, kernel)
    with warnings.catch_warnings():
        # An all-NaN kernel is a camera gap: it stays NaN, no warning needed.
        warnings.simplefilter("ignore", RuntimeWarning)
        out = np.nanmedian(views, axis=1)
    out[np.isnan(x)] = np.nan
    return out


def forward_fill(values: np.ndarray) -> np.ndarray:
    """Replace each NaN by the last finite value above it in its column."""
    out = values.copy()
    for j in range(out.shape[1]):
        col = out[:, j]
        finite = ~np.isnan(col)
        last = np.where(finite, np.arange(len(col)), 0)
        np.maximum.accumulate(last, out=last)
        filled = col[last]
        filled[~finite & (np.cumsum(finite) == 0)] = np.nan
        out[:, j] = filled
    return out


def input_columns(session: Session) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """Node ids in model-input order: the truth target first, then the reference nodes."""
    meta = session.meta
    targets = meta.target_ids
    if not targets:
        raise SessionError(f"{session.name}: no target node in session.json")
    truth = int(meta.extra.get("truth_target", targets[0]))
    ids = (truth, *meta.reference_ids)
    roles = tuple(ROLE_TARGET if i == truth else ROLE_REFERENCE for i in ids)
    return ids, roles


def prepare_session(session: Session, kernel: int = DEFAULT_KERNEL,
                    heading: bool = True) -> SessionSeries:
    """The session's model-ready series; `heading`: with its camera heading at each tick
    (camera.csv read, host.learning.heading), else none."""
    ids, roles = input_columns(session)
    ticks = session.ticks
    cols = [ticks.column(i) for i in ids]
    return SessionSeries(
        name=session.name,
        t_s=ticks.t_s,
        rssi_dbm=forward_fill(ticks.rssi_dbm[:, cols]).astype(np.float32),
        distance_m=median_filter(ticks.distance_m, kernel),
        node_ids=ids,
        node_roles=roles,
        tick_s=float(session.meta.tick_s),
        heading_deg=session_headings(session) if heading else None,
        heard_t_s=heard_times(ticks, ids[0]),
    )


def with_heading(series: SessionSeries) -> SessionSeries:
    """The target's column corrected for the session's antenna pattern, with the labels
    (rssi_dbm) and label-free (label_free_dbm); before with_model_input, as live."""
    if series.heading_deg is None:
        raise SessionError(f"{series.name}: no camera heading to correct the target with")
    heard = series.heard_t_s if series.heard_t_s is not None else series.t_s
    fix = correct_target(series.name, series.heading_deg, heard, series.rssi_dbm[:, 0],
                         series.distance_m, series.tick_s)
    labelled, label_free = series.rssi_dbm.copy(), series.rssi_dbm.copy()
    labelled[:, 0], label_free[:, 0] = fix.labelled_dbm, fix.label_free_dbm
    return replace(series, rssi_dbm=labelled, label_free_dbm=label_free, pattern=fix.fit,
                   target_free_dbm=law_reading(series.heading_deg, fix.label_free_dbm))


def with_model_input(series: SessionSeries, spec: ModelInput) -> SessionSeries:
    """The session's rows as the network's windows are cut from them, with the level in
    force at each tick (host.estimation.model_input: the same code the held replay and
    the live estimator run). Where the references' level is asked for, a session none of
    whose ticks has every reference heard is refused."""
    refs = reference_columns(series.node_roles)
    levels = spec.levels(series.t_s, series.rssi_dbm, refs)
    if spec.levelled and not np.isfinite(levels).any():
        raise SessionError(f"{series.name}: no reference reading to take the room's level from")
    label_free = None if series.label_free_dbm is None else spec.rows(series.label_free_dbm)
    return replace(series, rssi_dbm=spec.rows(series.rssi_dbm), level_dbm=levels,
                   model_input=spec, label_free_dbm=label_free)


def reference_columns(node_roles: tuple[str, ...]) -> list[int]:
    """The reference nodes' columns (every column but the target's)."""
    return [j for j, r in enumerate(node_roles) if r != ROLE_TARGET]


def held_at_row_interval(series: SessionSeries, interval_s: float) -> SessionSeries:
    """The session as a coordinator or a log writing a row every interval_s seconds would
    have given it, replayed at the tick (host.runtime.held_replay): every tick reads the
    latest row, a row holds each node's latest value at its time. Only ticks that bring a
    new row are `fresh` (the others repeat a window the model has already seen; live, the
    filter takes no evidence from them). The labels stay each tick's own distance."""
    if len(series.t_s) == 0 or interval_s <= series.tick_s:
        return series
    row_t, source = tick_rows(series.t_s, interval_s)  # the tick each row was written from
    row = in_force(row_t, series.t_s)  # the row in force at each tick
    if series.label_free_dbm is not None:
        raise SessionError(f"{series.name}: hold the rows before correcting the heading")
    heard = None if series.heard_t_s is None else series.heard_t_s[source[row]]
    return replace(series, rssi_dbm=series.rssi_dbm[source[row]],
                   fresh=np.append(True, np.diff(row) != 0), heard_t_s=heard)


def _spans_gap(t_s: np.ndarray, end: np.ndarray, window: int) -> np.ndarray:
    """Whether the window ending at each `end` holds a jump of more than GAP_S between
    rows (a stopped recorder): training splits there instead of bridging it."""
    gaps = np.r_[0, np.cumsum(np.diff(t_s) > GAP_S)]
    return gaps[end] != gaps[end - window + 1]


def make_windows(series: list[SessionSeries], window: int = WINDOW_TICKS) -> WindowSet:
    """Every complete window of every session (see module doc for what is dropped)."""
    if len({s.node_ids for s in series}) > 1:
        raise SessionError("sessions disagree on their nodes: "
                           + "; ".join(f"{s.name}: {list(s.node_ids)}" for s in series))
    corrected = {s.label_free_dbm is not None for s in series}
    if len(corrected) > 1:
        raise SessionError("some sessions are heading-corrected and some not: "
                           + ", ".join(s.name for s in series if s.label_free_dbm is None))
    parts = []
    for k, s in enumerate(series):
        if len(s.t_s) < window:
            continue
        x = np.lib.stride_tricks.sliding_window_view(s.rssi_dbm, window, axis=0)
        x = np.ascontiguousarray(x.transpose(0, 2, 1))  # (M, W, N)
        end = np.arange(window - 1, len(s.t_s))
        y = s.distance_m[end]
        keep = np.isfinite(x).all(axis=(1, 2)) & np.isfinite(y) & ~_spans_gap(s.t_s, end,
                                                                            window)
        if s.fresh is not None:  # a held series: only the windows a new row completes
            keep &= s.fresh[end]
        level = s.level_dbm[end[keep]] if s.level_dbm is not None else 0.0
        refs = reference_columns(s.node_roles)
        x = s.model_input.finish(x[keep], level, refs)
        free = target = None
        if s.label_free_dbm is not None:  # the same windows, corrected label-free
            view = np.lib.stride_tricks.sliding_window_view(s.label_free_dbm, window, axis=0)
            free = s.model_input.finish(np.ascontiguousarray(view.transpose(0, 2, 1)[keep]),
                                        level, refs)
            if s.target_free_dbm is not None:
                target = s.target_free_dbm[end[keep]]
        parts.append((x, y[keep], end[keep], s.t_s[end[keep]], np.full(keep.sum(), k), free,
                      target))
    if not parts or sum(len(p[1]) for p in parts) == 0:
        without_truth = [s.name for s in series if not np.isfinite(s.distance_m).any()]
        hint = (f" ({', '.join(without_truth)}: no camera distance at all; a session needs "
                "camera.csv: record with --camera, or simulate with `python -m host.sim "
                "session --sil`)" if without_truth else "")
        counts = ", ".join(f"{s.name} ({len(s.t_s)} ticks)" for s in series)
        raise SessionError(f"no complete windows of {window} ticks with a camera distance "
                           f"in {counts}" + hint)
    x, y, end, t, sess = (np.concatenate([p[i] for p in parts]) for i in range(5))
    free = (np.concatenate([p[5] for p in parts]).astype(np.float32)
            if corrected == {True} else None)
    target = (np.concatenate([p[6] for p in parts]).astype(np.float64)
              if corrected == {True} and all(p[6] is not None for p in parts) else None)
    # copy=False: the windows are float32 already, and a copy of 1.6 M of them is 630 MB
    return WindowSet(x.astype(np.float32, copy=False), y.astype(np.float64, copy=False),
                     end.astype(np.int64, copy=False), t, sess.astype(np.int64, copy=False),
                     tuple(s.name for s in series), free, target)


@dataclass
class Normaliser:
    """Per-node z-normalisation of RSSI (dBm), fitted on training windows only."""

    mean: np.ndarray  # (N,)
    std: np.ndarray  # (N,)

    @classmethod
    def fit(cls, x_dbm: np.ndarray) -> Normaliser:
        """The mean and std of each node over every tick of every window, in float64.
        A chunk of rows at a time, without a float64 copy of the windows: numpy sums a
        column row after row, so carrying the running sum in as the first row of the
        next chunk adds in the same order, and the result is the same bits as
        np.mean / np.std of the whole float64 array (tests/test_dataset.py)."""
        flat = x_dbm.reshape(-1, x_dbm.shape[-1])
        mean = flat.mean(axis=0, dtype=np.float64)
        total: np.ndarray | None = None
        for start in range(0, len(flat), NORMALISE_CHUNK_ROWS):
            square = flat[start:start + NORMALISE_CHUNK_ROWS].astype(np.float64) - mean
            square *= square
            if total is not None:
                square = np.vstack([total[None], square])
            total = np.add.reduce(square, axis=0)
        if total is None:  # no rows: NaN, as np.std of nothing
            total = np.full(flat.shape[-1], np.nan)
        return cls(mean, np.maximum(np.sqrt(total / len(flat)), STD_FLOOR_DB))

    def apply(self, x_dbm: np.ndarray) -> np.ndarray:
        """(x − mean) / std as float32, a chunk of rows at a time (the same arithmetic
        per element, without a float64 temporary of the whole array)."""
        out = np.empty(x_dbm.shape, np.float32)
        rows, into = x_dbm.reshape(-1, x_dbm.shape[-1]), out.reshape(-1, x_dbm.shape[-1])
        for start in range(0, len(rows), NORMALISE_CHUNK_ROWS):
            part = slice(start, start + NORMALISE_CHUNK_ROWS)
            into[part] = (rows[part] - self.mean) / self.std
        return out


@dataclass
class DistanceBins:
    """Equal-width distance bins over the training range; a bin predicts its centre."""

    edges: np.ndarray  # (n_bins + 1,) metres

    @classmethod
    def fit(cls, y_m: np.ndarray, n_bins: int = N_BINS) -> DistanceBins:
        lo, hi = float(np.min(y_m)), float(np.max(y_m))
        if hi <= lo:  # a robot that never moved: give the bins a nominal 1 cm width
            hi = lo + 0.01 * n_bins
        return cls(np.linspace(lo, hi, n_bins + 1))

    @property
    def n_bins(self) -> int:
        return len(self.edges) - 1

    @property
    def width_m(self) -> float:
        return float(self.edges[1] - self.edges[0])

    @property
    def centres(self) -> np.ndarray:
        return (self.edges[:-1] + self.edges[1:]) / 2

    def label(self, y_m: np.ndarray) -> np.ndarray:
        """Bin index of each distance; distances outside the training range clip to the ends."""
        idx = np.floor((np.asarray(y_m) - self.edges[0]) / self.width_m).astype(np.int64)
        return np.clip(idx, 0, self.n_bins - 1)

    def centre(self, label: np.ndarray) -> np.ndarray:
        return self.centres[np.asarray(label)]


def fingerprint(series: list[SessionSeries]) -> str:
    """SHA-256 over everything the models see: node order, RSSI and filtered distance."""
    h = hashlib.sha256()
    for s in series:
        h.update(s.name.encode())
        h.update(np.asarray(s.node_ids, dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(s.rssi_dbm, dtype=np.float32).tobytes())
        h.update(np.ascontiguousarray(s.distance_m, dtype=np.float64).tobytes())
    return h.hexdigest()
