"""One target's live state as a plain dict: what MQTT publishes and the web view draws.

Fields (docs/integration.md is the reference for users):
  site, target, time (UTC, ISO 8601), t_s (source clock), status ("ok",
  "degraded", "no-estimate"), reason (why not ok, else None), distance_m,
  interval_low_m / interval_high_m / interval_level / interval_method (the
  uncertainty interval), probability (of the chosen bin), bin, node_ages_s and
  rssi_dbm (per window column: the target's id, then the reference ids), truth
  (camera distance, position and heading with its source, or None), running_mae_m,
  running_constant_mae_m and mae_count (None without ground truth), heading (None
  for a target that never had one; else deg, age_s, source, fresh (within its age
  limit), used (its heading term removed from the target's RSSI) and pattern:
  source "learned" or "file", peak_to_peak_db, peak_to_peak_sd_db, settled, readings,
  path_loss (None when the filter weighs no path-loss law; else warm, level_db,
  sigma_db, exponent)).

The interval: if the tick result carries its own (`interval_lo_m` /
`interval_hi_m`, the forward filter's stated interval around its estimate), those are
used as they are ("method": "tracker"); otherwise the central `interval_level` of the
model's bin probabilities, linear within a bin ("bin-probabilities"); for a result
without probabilities, the chosen bin's edges ("bin", no level). The level is the
result's own (`--interval`, else the model's, else 0.8), so every output states the
level the bounds were drawn at.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np

from host.core.defaults import INTERVAL
from host.core.session import SessionMeta
from host.runtime.output import TruthColumns
from host.runtime.tick_result import TickResult, has_estimate

# indexed by STATUS_OK / _DEGRADED / _NONE / _IMPLAUSIBLE
STATE_STATUS = ("ok", "degraded", "no-estimate", "implausible")


@dataclass(frozen=True)
class TruthSnapshot:
    """The ground truth of one tick, copied (the running errors keep changing)."""

    target_id: int | None
    distance_m: float = math.nan
    position: tuple[float, float] | None = None
    mae_m: float = math.nan
    constant_mae_m: float = math.nan
    count: int = 0
    heading: tuple[float, str] | None = None  # degrees, and "marker" or "motion"

    @classmethod
    def of(cls, columns: TruthColumns, position: tuple[float, float] | None = None,
           heading: tuple[float, str] | None = None) -> TruthSnapshot:
        if columns.target_id is None:
            return NO_TRUTH_SNAPSHOT
        e = columns.error
        return cls(columns.target_id, columns.truth_m, position, e.model.mae_m,
                   e.constant.mae_m, e.count, heading)


NO_TRUTH_SNAPSHOT = TruthSnapshot(None)


PositionAt = Callable[[float], tuple[float, float] | None]
HeadingAt = Callable[[float], tuple[float, str] | None]


def truth_snapshot(truth: TruthColumns, t_s: float, position_at: PositionAt | None,
                   heading_at: HeadingAt | None = None) -> TruthSnapshot:
    """The tick's ground truth, with the camera position and heading when a track gives
    them (host.runtime.truth.CameraTruth.position_at / heading_at)."""
    if truth.target_id is None:
        return TruthSnapshot.of(truth)
    position = position_at(t_s) if position_at is not None else None
    heading = heading_at(t_s) if heading_at is not None else None
    return TruthSnapshot.of(truth, position, heading)


class RateGate:
    """Lets at most `rate_hz` calls a second through, on the monotonic clock: each
    period starts where the last one was due, so the rate does not drift, unless the
    caller fell a whole period behind."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self._next_due = 0.0

    def due(self) -> bool:
        now = time.monotonic()
        if now < self._next_due:
            return False
        self._next_due = (self._next_due + self.period_s if now - self._next_due < self.period_s
                          else now + self.period_s)
        return True


def central_interval(probabilities: np.ndarray, edges: np.ndarray,
                     level: float = INTERVAL) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) in metres of the central `level` of each row's bin distribution.

    The mass is taken as spread evenly within each bin, so the bounds fall between
    bin edges. NaN rows (no estimate) give NaN bounds."""
    p = np.asarray(probabilities, dtype=np.float64)
    if p.ndim != 2 or not len(p):
        return np.full(len(p), np.nan), np.full(len(p), np.nan)
    tail = (1.0 - level) / 2.0
    cdf = np.cumsum(p, axis=1)
    rows = np.arange(len(p))

    def bound(q: float) -> np.ndarray:
        i = np.minimum((cdf < q).sum(axis=1), p.shape[1] - 1)
        before = np.where(i > 0, cdf[rows, np.maximum(i - 1, 0)], 0.0)
        mass = p[rows, i]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.clip(np.where(mass > 0, (q - before) / mass, 0.5), 0.0, 1.0)
        value = edges[i] + frac * (edges[i + 1] - edges[i])
        return np.where(np.isfinite(cdf[:, -1]), value, np.nan)

    return bound(tail), bound(1.0 - tail)


def _r(value: float, digits: int = 3) -> float | None:
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def target_states(result: TickResult, edges: np.ndarray, site: str,
                  truth: TruthSnapshot = NO_TRUTH_SNAPSHOT, now: str | None = None
                  ) -> list[dict[str, object]]:
    """Every target's state at this tick, in the result's row order."""
    now = utc_now() if now is None else now
    low, high, method = _intervals(result, edges)
    labels = [str(label) for label in result.node_labels]
    states = []
    for row, target in enumerate(result.target_ids.tolist()):
        status = int(result.status[row])
        has = bool(has_estimate(status))
        keys = [str(target) if label == "target" else label for label in labels]
        rssi = (result.rssi_dbm[row].tolist() if result.rssi_dbm is not None
                else [math.nan] * len(keys))
        mine = truth.target_id == target
        states.append({
            "site": site,
            "target": target,
            "time": now,
            "t_s": round(result.t_s, 3),
            "status": STATE_STATUS[status],
            "reason": result.reasons.get(row),
            "distance_m": _r(result.distance_m[row]) if has else None,
            "interval_low_m": _r(low[row]) if has else None,
            "interval_high_m": _r(high[row]) if has else None,
            "interval_level": result.interval_level if has and method != "bin" else None,
            "interval_method": method if has else None,
            "probability": _r(result.confidence[row]) if has else None,
            "bin": int(result.bin[row]) if has else None,
            "node_ages_s": dict(zip(keys, map(_r, result.ages_s[row].tolist()), strict=True)),
            "rssi_dbm": dict(zip(keys, map(_r, rssi), strict=True)),
            "truth": _truth(truth) if mine else None,
            "running_mae_m": _r(truth.mae_m, 4) if mine else None,
            "running_constant_mae_m": _r(truth.constant_mae_m, 4) if mine else None,
            "mae_count": truth.count if mine else None,
            "heading": _heading(result, row),
        })
    return states


def _heading(result: TickResult, row: int) -> dict[str, object] | None:
    """The target's heading: in use (within its age limit) or not; None if never heard."""
    if result.heading_age_s is None or not math.isfinite(float(result.heading_age_s[row])):
        return None
    deg = float(result.heading_deg[row]) if result.heading_deg is not None else math.nan
    fresh = math.isfinite(deg)
    pattern = result.pattern[row] if result.pattern else None
    return {"deg": _r(deg) if fresh else None, "age_s": _r(result.heading_age_s[row]),
            "source": result.heading_source[row] if result.heading_source else None,
            "fresh": fresh, "used": fresh and pattern is not None,
            "pattern": pattern.to_dict() if pattern is not None else None}


def _truth(truth: TruthSnapshot) -> dict[str, object] | None:
    if not math.isfinite(truth.distance_m):
        return None
    x, y = truth.position if truth.position is not None else (math.nan, math.nan)
    heading, source = truth.heading if truth.heading is not None else (math.nan, None)
    return {"distance_m": _r(truth.distance_m), "x_m": _r(x), "y_m": _r(y),
            "heading_deg": _r(heading, 1), "heading_source": source}


def _intervals(result: TickResult, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    own_low, own_high = result.interval_lo_m, result.interval_hi_m
    if own_low is not None and own_high is not None and np.isfinite(own_low).any():
        return np.asarray(own_low), np.asarray(own_high), "tracker"
    if result.probabilities is not None:
        low, high = central_interval(result.probabilities, edges, result.interval_level)
        return low, high, "bin-probabilities"
    chosen = np.where(result.bin >= 0, result.bin, 0)
    return edges[chosen], edges[chosen + 1], "bin"


def layout(meta: SessionMeta | None, site: str, edges: list[float], model_name: str,
           constant_m: float | None, stale_after_s: float | None = None,
           max_age_s: float | None = None) -> dict[str, object]:
    """What the page needs to draw a site's arena: WAP, reference nodes, the model's range.

    Without a session (a live port) the positions are unknown: the page then draws the
    WAP alone with the distance rings."""
    nodes: list[dict[str, object]] = []
    wap = None
    if meta is not None:
        wap = {"x_m": meta.wap.x_m, "y_m": meta.wap.y_m}
        nodes = [{"id": n.node_id, "x_m": n.x_m, "y_m": n.y_m} for n in meta.nodes
                 if n.role != "target" and n.x_m is not None and n.y_m is not None]
    return {"site": site, "wap": wap, "nodes": nodes, "max_distance_m": float(edges[-1]),
            "bin_edges_m": [float(e) for e in edges], "model": model_name,
            "constant_m": constant_m, "session": meta.name if meta is not None else None,
            "stale_after_s": stale_after_s, "max_age_s": max_age_s, "time": utc_now()}
