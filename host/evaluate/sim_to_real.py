"""An exported model on recordings it was not trained on: `host.evaluate --onnx MODEL`.

Each recording (a session directory, or the authors' CSV files) is replayed at the
model's tick with the coordinator's latest-value semantics (host.runtime.held_replay:
a row is held until the next one), the network estimates every complete window, and
each recorded row is scored once, by the estimate of the last tick it was in force
(what a user saw just before the next reading). Truth is the recording's camera
distance median-filtered over 11 rows, as the authors and our training filter it.
Beside every figure: the model's own constant prediction (`constant_prediction_m`,
its training mean) scored on the same rows. Intervals are 95 % moving-block
bootstrap intervals over blocks of 30 s of rows (host.learning.metrics).

Two diagnostics of the recording itself stand beside them: the lag at which its target
RSSI correlates best with the camera (host.estimation.lag), and what a perfect reading of a
signal that late would score: the camera's own distance shifted by that lag, against
the distance now, with the constant on the same rows (`truth_at_lag`). Where that is
no better than the constant, no causal estimator reading the target link can be
expected to beat the constant either.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from host.core.errors import InputError
from host.core.session import TICKS_FILE, Session
from host.estimation.lag import correlation, peak_lag, shifted
from host.learning.dataset import DEFAULT_KERNEL, DistanceBins, load_sessions, median_filter
from host.learning.heading import heard_times, session_headings
from host.learning.metrics import WindowErrors, block_bootstrap, summarise_errors
from host.runtime.held_replay import RowHeading, replay_held
from host.runtime.onnx_model import ModelMetadata, load_model

PROTOCOL = "sim-to-real"
BLOCK_S = 30.0
N_BOOT = 500


def _interval(value: float, lo: float, hi: float) -> dict[str, float]:
    return {"value": value, "lo": lo, "hi": hi}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rows_file(session: Session) -> Path:
    """The file that holds a session's rows, for an error to name (the directory when
    it has no ticks.csv: its rows came from raw.bin)."""
    ticks = Path(session.path) / TICKS_FILE
    return ticks if ticks.exists() else Path(session.path)


def truth_at_lag(truth: np.ndarray, lag_s: float, interval_s: float,
                 constant_m: float) -> tuple[float, float]:
    """(MAE cm of the camera distance `lag_s` earlier (later, for lag_s < 0) against the
    distance now, the constant's MAE cm on the same rows): what a perfect reading of a
    signal that runs lag_s behind the robot would score. `truth` is on the recording's
    own row grid, NaN where a row is not scored; NaN where the lag leaves no row."""
    if not (np.isfinite(lag_s) and np.isfinite(interval_s) and interval_s > 0):
        return float("nan"), float("nan")
    k = int(round(lag_s / interval_s))
    if abs(k) >= len(truth):
        return float("nan"), float("nan")
    then, now = shifted(truth, truth, k)
    ok = np.isfinite(now) & np.isfinite(then)
    if not ok.any():
        return float("nan"), float("nan")
    return (100 * float(np.mean(np.abs(then[ok] - now[ok]))),
            100 * float(np.mean(np.abs(constant_m - now[ok]))))


def recorded_heading(session: Session, meta: ModelMetadata) -> RowHeading | None:
    """The session's camera heading at each row with its target's receive times, for a
    model trained on heading-corrected input (None where the session has no heading:
    its target is then read uncorrected, as live without a heading source)."""
    heading = session_headings(session)
    if heading is None:
        return None
    target = meta.node_ids[meta.target_column]
    return RowHeading(heading, heard_times(session.ticks, target))


def evaluate_onnx(onnx: Path, data: Path, kernel: int = DEFAULT_KERNEL,
                  n_boot: int = N_BOOT, seed: int = 0) -> list[dict[str, Any]]:
    """One result row per recording in `data`."""
    model = load_model(onnx, threads=1)
    meta = model.meta
    if meta.constant_prediction_m is None:
        raise InputError("the model's metadata has no constant_prediction_m (export it "
                         "again with `python -m export`)", onnx)
    bins = DistanceBins(np.asarray(meta.bin_edges_m, dtype=np.float64))
    digest = _sha256(onnx)
    rows = []
    for session in load_sessions(data):
        table = session.ticks
        heading = recorded_heading(session, meta) if meta.heading_corrected else None
        est = replay_held(model, table.t_s, table.rssi_dbm, table.node_ids, heading)
        if len(est.row) < 3:
            raise InputError(f"{session.name}: {len(table.t_s)} rows, fewer than 3 with a "
                             f"complete window of {meta.window} ticks", _rows_file(session))
        # One score per recorded row: the last tick at which it was in force.
        last = np.flatnonzero(np.append(np.diff(est.row) != 0, True))
        row, estimate, raw = est.row[last], est.distance_m[last], est.raw_distance_m[last]
        lo, hi = est.lo_m[last], est.hi_m[last]
        truth = median_filter(table.distance_m, kernel)[row]
        ok = np.isfinite(truth)
        row, estimate, truth, raw, lo, hi = (a[ok] for a in (row, estimate, truth, raw, lo, hi))
        if len(row) < 3:
            raise InputError(f"{session.name}: fewer than 3 rows with a complete window of "
                             f"{meta.window} ticks and a camera distance", _rows_file(session))
        interval = float(np.median(np.diff(table.t_s)))
        block = max(1, int(round(BLOCK_S / interval)))
        mine = summarise_errors(WindowErrors.of(truth, estimate, bins), block, n_boot, seed)
        unfiltered = summarise_errors(WindowErrors.of(truth, raw, bins), block, n_boot, seed)
        covered = ((lo <= truth) & (truth <= hi)).astype(np.float64)
        cov_lo, cov_hi = block_bootstrap(covered[:, None], lambda c: float(c.mean()), block,
                                         n_boot, seed)
        const = summarise_errors(WindowErrors.of(truth, np.full(len(truth),
                                                                meta.constant_prediction_m),
                                                 bins), block, n_boot, seed)
        # How far the estimate runs behind the camera (a filter lags its input), beside how
        # far the recording's own target RSSI does (host.estimation.lag; docs/simulator.md).
        # On the recording's own rows (NaN where a row was not scored), so that a shift
        # by k rows is k row intervals even across rows left out.
        scored_truth = np.full(len(table.t_s), np.nan)
        scored_estimate = np.full(len(table.t_s), np.nan)
        scored_truth[row], scored_estimate[row] = truth, estimate
        est_lag, est_lag_corr = peak_lag(scored_truth, scored_estimate, interval)
        loss = -table.rssi_dbm[:, table.column(meta.node_ids[meta.target_column])]
        rssi_lag = peak_lag(scored_truth, loss.astype(np.float64), interval)[0]
        # How much that lag costs whatever the model: the camera's own distance, as late
        # (or early) as the RSSI runs, scored against the distance now.
        late_mae, late_constant = truth_at_lag(scored_truth, rssi_lag, interval,
                                               meta.constant_prediction_m)
        pairs = np.column_stack([estimate, truth])
        # A resample whose estimates are all equal has no correlation to speak of: 0.
        corr_lo, corr_hi = block_bootstrap(
            pairs, lambda p: np.nan_to_num(correlation(p[:, 0], p[:, 1])), block, n_boot, seed)
        rows.append({
            "protocol": PROTOCOL, "session": session.name, "onnx": str(onnx),
            "onnx_sha256": digest, "model": meta.model_name, "n_rows": int(len(truth)),
            "row_interval_s": interval, "tick_s": meta.tick_s, "kernel": kernel,
            "block_rows": block, "constant_m": meta.constant_prediction_m,
            "mae_cm": _interval(mine.mae_cm.value, mine.mae_cm.lo, mine.mae_cm.hi),
            "constant_mae_cm": _interval(const.mae_cm.value, const.mae_cm.lo, const.mae_cm.hi),
            "median_cm": mine.median_cm.value, "constant_median_cm": const.median_cm.value,
            "corr": _interval(correlation(estimate, truth), corr_lo, corr_hi),
            "bin_accuracy": _interval(mine.bin_accuracy.value, mine.bin_accuracy.lo,
                                      mine.bin_accuracy.hi),
            "constant_bin_accuracy": const.bin_accuracy.value,
            "estimate_mean_m": float(np.mean(estimate)), "truth_mean_m": float(np.mean(truth)),
            "estimate": "filtered posterior median (host.infer's distance)",
            "raw_mae_cm": _interval(unfiltered.mae_cm.value, unfiltered.mae_cm.lo,
                                    unfiltered.mae_cm.hi),
            "raw_corr": correlation(raw, truth),
            "interval_coverage": _interval(float(covered.mean()), cov_lo, cov_hi),
            "distinct_bins": int(len(np.unique(est.bin))),
            "estimate_peak_lag_s": est_lag, "estimate_peak_corr": est_lag_corr,
            "rssi_peak_lag_s": rssi_lag,
            # Rows spaced at an assigned interval (the authors' sorted files): the lags
            # and the block length in seconds are approximate.
            "approximate_times": session.meta.approximate_times,
            "truth_at_rssi_lag_mae_cm": late_mae,
            "truth_at_rssi_lag_constant_mae_cm": late_constant,
            # the camera's heading, corrected label-free as live, for a model that wants it
            "heading": "camera" if heading is not None else "none",
        })
    return rows


def _fmt(i: dict[str, float], digits: int = 1, scale: float = 1.0) -> str:
    return (f"{i['value'] * scale:.{digits}f} "
            f"[{i['lo'] * scale:.{digits}f}, {i['hi'] * scale:.{digits}f}]")


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| protocol | session | rows | model MAE cm | constant MAE cm | corr(estimate, "
             "truth) | 80 % interval coverage % | unfiltered arg-max MAE cm (corr) "
             "| bin acc. % | constant bin acc. % | estimate, RSSI behind the camera s "
             "| the camera's own distance that late, MAE cm (constant) |",
             "|" + "---|" * 12]
    for r in rows:
        lines.append(f"| {r['protocol']} | {r['session']} | {r['n_rows']} | {_fmt(r['mae_cm'])} "
                     f"| {_fmt(r['constant_mae_cm'])} ({r['constant_m']:.2f} m) "
                     f"| {_fmt(r['corr'], 2)} | {_fmt(r['interval_coverage'], 0, 100)} "
                     f"| {r['raw_mae_cm']['value']:.1f} ({r['raw_corr']:+.2f}) "
                     f"| {_fmt(r['bin_accuracy'], 1, 100)} "
                     f"| {100 * r['constant_bin_accuracy']:.1f} "
                     f"| {'≈' if r.get('approximate_times') else ''}"
                     f"{r.get('estimate_peak_lag_s', float('nan')):+.0f} "
                     f"({r.get('estimate_peak_corr', float('nan')):+.2f}), "
                     f"{'≈' if r.get('approximate_times') else ''}"
                     f"{r.get('rssi_peak_lag_s', float('nan')):+.0f} "
                     f"| {r.get('truth_at_rssi_lag_mae_cm', float('nan')):.1f} "
                     f"({r.get('truth_at_rssi_lag_constant_mae_cm', float('nan')):.1f}) |")
    worse = [r["session"] for r in rows if r["mae_cm"]["value"] > r["constant_mae_cm"]["value"]]
    negative = [r["session"] for r in rows if not r["corr"]["value"] > 0]
    lines.append("")
    if any(r.get("approximate_times") for r in rows):
        lines.append("≈: the recording's rows are spaced at an assigned interval (the "
                     "authors' sorted files, whose T is not the rows' time): its lags in "
                     "seconds are approximate.")
    lines.append(f"MAE above the constant's on {len(worse)} of {len(rows)} sessions"
                 + (f" ({', '.join(worse)})" if worse else "") + "; correlation not positive on "
                 f"{len(negative)}" + (f" ({', '.join(negative)})" if negative else "") + ".")
    return "\n".join(lines)


def merge_rows(existing: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Earlier rows kept, except those this run replaces (same protocol, session, model file)."""
    keys = {(r["protocol"], r["session"], r["onnx_sha256"]) for r in new}
    kept = [r for r in existing
            if (r.get("protocol"), r.get("session"), r.get("onnx_sha256")) not in keys]
    return kept + new
