"""The robot's heading in training and evaluation: the camera's heading at each tick, and
the target's column corrected by the session's antenna pattern before the network's
input is made (host.estimation.model_input runs after this, as in the live path).

The target's RSSI is level − 10 n log10 d + g(heading) + noise (host.estimation.antenna),
g differing after every remount, so the correction is the session's own:

- a session the fold only trains on: its pattern fitted with its camera labels
  (`fit_pattern` on the camera-labelled ticks, the path-loss law of the camera's
  distance fitted with it, so that the part of the RSSI that distance explains is not
  taken for a pattern where the robot's heading follows its lane), subtracted from every
  tick with a heading. The network learns heading-free target RSSI.
- a session the fold tests on: the label-free pattern learned causally from a flat start
  (host.estimation.heading_term.label_free_corrected, the live estimator's own steps),
  which is what a lab gets in a new session without the camera's distance.

A tick's heading is the newest camera heading at or before it (any source: the marker's,
the direction of motion, an imported one; only trusted frames), unused when older than
the live heading age limit (host.core.defaults.HEADING_MAX_AGE_S), exactly as the live
path takes camera.csv's headings (`host.infer --heading-from camera`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from host.core.camera_file import CameraSample, read_camera
from host.core.defaults import HEADING_MAX_AGE_S
from host.core.errors import InputError
from host.core.session import CAMERA_FILE, Session, TickTable
from host.estimation.antenna import DEFAULT_DECORRELATION_S, AntennaError, PatternFit, fit_pattern
from host.estimation.heading_term import label_free_corrected

# TrainConfig.use_heading: "auto" corrects when every session has a camera heading.
USE_HEADING = ("auto", "on", "off")


def tick_headings(samples: Sequence[CameraSample], t_s: np.ndarray,
                  max_age_s: float = HEADING_MAX_AGE_S) -> np.ndarray:
    """(T,) the heading (degrees in [0, 360)) in force at each tick: the newest trusted
    camera sample with a finite heading taken at or before it, NaN before the first and
    where that one is more than `max_age_s` old (host.link.heading_input's rule: the age
    to the microsecond)."""
    usable = [(c.t_s, c.heading_deg % 360.0) for c in samples
              if c.quality > 0 and math.isfinite(c.heading_deg)]
    ticks = np.asarray(t_s, dtype=np.float64)
    if not usable:
        return np.full(len(ticks), np.nan)
    times = np.array([t for t, _ in usable])
    values = np.array([h for _, h in usable])
    order = np.argsort(times, kind="stable")
    times, values = times[order], values[order]
    i = np.searchsorted(times, ticks, side="right") - 1
    age = np.maximum(0.0, np.round(ticks - times[np.maximum(i, 0)], 6))
    return np.where((i >= 0) & (age <= max_age_s), values[np.maximum(i, 0)], np.nan)


def session_headings(session: Session, max_age_s: float = HEADING_MAX_AGE_S
                     ) -> np.ndarray | None:
    """The session's camera heading at each of its ticks, or None when it has none (no
    camera.csv, one from before the heading column, or no finite heading in it)."""
    path = session.path / CAMERA_FILE
    if not path.is_file():
        return None
    heading = tick_headings(read_camera(path, torn_tail_ok=True), session.ticks.t_s, max_age_s)
    return heading if np.isfinite(heading).any() else None


def heard_times(table: TickTable, node_id: int) -> np.ndarray:
    """(T,) when the reading of `node_id` in force at each tick was received (its tick
    time minus its age, to the microsecond, as the live estimator takes it); NaN before
    its first reading."""
    j = table.column(node_id)
    with np.errstate(invalid="ignore"):
        heard = np.round(table.t_s - table.age_s[:, j].astype(np.float64), 6)
    known = np.isfinite(table.rssi_dbm[:, j]) & np.isfinite(heard)
    last = np.maximum.accumulate(np.where(known, np.arange(len(heard)), -1))
    return np.where(last >= 0, heard[np.maximum(last, 0)], np.nan)


@dataclass(frozen=True)
class HeadingCorrection:
    """One session's target column both ways, and the labelled pattern's fit."""

    labelled_dbm: np.ndarray  # (T,) float32: minus the pattern fitted with the labels
    label_free_dbm: np.ndarray  # (T,) float32: minus the causal label-free pattern
    fit: PatternFit


def labelled_fit(heading_deg: np.ndarray, rssi_dbm: np.ndarray, distance_m: np.ndarray,
                 fresh: np.ndarray, tick_s: float, name: str) -> PatternFit:
    """The session's pattern, fitted with the path-loss law of the camera's distance on
    the ticks that bring a new reading (a held one is not new evidence)."""
    try:
        return fit_pattern(np.where(fresh, heading_deg, np.nan), rssi_dbm,
                           effective_fraction=min(tick_s / DEFAULT_DECORRELATION_S, 1.0),
                           distance_m=distance_m)
    except AntennaError as exc:
        raise InputError(f"{name}: cannot fit the antenna pattern with the camera's labels "
                         f"({exc})") from None


def correct_target(name: str, heading_deg: np.ndarray, heard_t_s: np.ndarray,
                   rssi_dbm: np.ndarray, distance_m: np.ndarray,
                   tick_s: float) -> HeadingCorrection:
    """The target's column (T,) corrected with the labels and label-free (module note)."""
    rssi = np.asarray(rssi_dbm, dtype=np.float32)
    heard = np.asarray(heard_t_s, dtype=np.float64)
    fresh = np.isfinite(heard) & np.append(True, np.diff(heard) != 0)
    fit = labelled_fit(heading_deg, rssi, distance_m, fresh, tick_s, name)
    gain = fit.pattern.gain_db(np.asarray(heading_deg, dtype=np.float32))
    labelled = np.where(np.isfinite(gain), rssi - gain, rssi).astype(np.float32)
    return HeadingCorrection(labelled, label_free_corrected(heard, heading_deg, rssi), fit)


def resolve_use_heading(setting: str, names: Sequence[str], has_heading: Sequence[bool]
                        ) -> bool:
    """Whether training corrects for heading: "on" (refused when a session has none),
    "off", or "auto" (on when every session has a camera heading)."""
    if setting not in USE_HEADING:
        raise InputError(f"unknown use_heading {setting!r} (have: {', '.join(USE_HEADING)})")
    missing = [n for n, h in zip(names, has_heading, strict=True) if not h]
    if setting == "on" and missing:
        raise InputError("use_heading is on but these sessions have no camera heading "
                         f"(camera.csv heading_deg): {', '.join(missing)}")
    return setting == "on" or (setting == "auto" and bool(names) and not missing)
