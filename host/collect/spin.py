"""The per-mount antenna calibration: the target's heading pattern from a recorded session.

`python -m host.collect spin --out DIR` records a session while the robot turns in place
(two turns or more, anywhere in the room), then fits g(heading) to the target's RSSI:
in place the distance does not change, so the RSSI is the level plus g plus noise.
`python -m host.collect fit-antenna SESSION` fits the same from any recorded stretch
with the camera's distance, the path-loss law fitted beside the pattern.

The heading comes, in this order, from a JSON-lines heading file (host.link.heading_input's
format: a robot's odometry, a gyro's log), else from the camera's ArUco marker
(camera.csv's heading_deg where heading_source is "marker": the direction of motion
says nothing in a spin, and only the front when driving forwards, so it is not used),
else, for a spin, from the assumption that the robot turned at a steady rate through
`turns` full turns over the stretch (said so in the file and the printout). The
pattern is written to DIR/antenna.json;
`host.infer --antenna DIR/antenna.json` uses it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.core.camera_file import read_camera
from host.core.errors import InputError
from host.core.session import CAMERA_FILE, Session, load_session
from host.estimation.antenna import (
    ANTENNA_FILE,
    DEFAULT_DECORRELATION_S,
    DEFAULT_ORDER,
    AntennaError,
    PatternFit,
    fit_pattern,
    write_antenna_file,
)
from host.link.heading_input import read_heading_file
from host.link.ticks import interpolate_heading

# Less of the circle than this and the pattern is mostly guessed.
MIN_SPAN_DEG = 300.0
HEADING_STEADY = "steady turn (assumed)"


@dataclass(frozen=True)
class AntennaCalibration:
    fit: PatternFit
    target: int
    heading_source: str
    path: Path

    def lines(self) -> list[str]:
        f = self.fit
        p = f.pattern
        lines = [f"wrote {self.path}: target {self.target}, heading from {self.heading_source}",
                 f"  peak to peak {p.peak_to_peak_db():.1f} dB ± {p.peak_to_peak_sd_db():.1f}"
                 f" (std over headings {p.std_db():.1f} dB), "
                 f"{'settled' if p.settled else 'NOT settled: turn longer'}",
                 f"  fit: R² {f.r2:.2f}, rms residual {f.rms_db:.2f} dB over {f.n} ticks, "
                 f"headings cover {f.heading_span_deg:.0f}°"]
        if np.isfinite(f.exponent):
            lines.append(f"  path-loss exponent fitted beside it: {f.exponent:.2f}")
        return lines


def _target(session: Session, target: int | None) -> int:
    targets = [n.node_id for n in session.meta.nodes if n.role == "target"]
    if target is None:
        if len(targets) != 1:
            raise InputError(f"the session has {len(targets)} target nodes "
                             f"({targets}): name one with --target", session.path)
        return targets[0]
    if target not in session.ticks.node_ids:
        raise InputError(f"node {target} is not in the session (nodes "
                         f"{list(session.ticks.node_ids)})", session.path)
    return target


def _headings(session: Session, target: int, t: np.ndarray, heading_file: Path | None,
              turns: float | None) -> tuple[np.ndarray, str]:
    if heading_file is not None:
        records = [r for r in read_heading_file(heading_file) if r.target == target]
        if not records:
            raise InputError(f"no heading of target {target}", heading_file)
        rt = np.array([r.t_s for r in records])
        order = np.argsort(rt, kind="stable")
        rt = rt[order]
        unwrapped = np.degrees(np.unwrap(np.radians(np.array(
            [records[i].heading_deg for i in order]))))
        heading = np.interp(t, rt, unwrapped, left=np.nan, right=np.nan)
        return heading, f"{heading_file}"
    camera = Path(session.path) / CAMERA_FILE
    if camera.exists():
        marked = [c for c in read_camera(camera) if c.heading_source == "marker"]
        if len(marked) >= 10:
            heading, _ = interpolate_heading(marked, t)
            return heading, "the camera's marker"
    if turns is None:
        raise InputError("no heading: give a --heading-from FILE, record with the camera's "
                         "marker, or (for a spin) --turns", session.path)
    return 360.0 * turns * (t - t[0]) / max(t[-1] - t[0], 1e-9), HEADING_STEADY


def calibrate_antenna(session_dir: Path, out: Path | None = None, target: int | None = None,
                      heading_file: Path | None = None, turns: float | None = None,
                      with_distance: bool = False, start_s: float | None = None,
                      end_s: float | None = None, order: int = DEFAULT_ORDER
                      ) -> AntennaCalibration:
    """Fit and write the target's pattern from a recorded session (module note)."""
    session = load_session(session_dir)
    table = session.ticks
    node = _target(session, target)
    rssi = table.rssi_dbm[:, table.column(node)].astype(np.float64)
    keep = np.isfinite(rssi)
    if start_s is not None:
        keep &= table.t_s >= start_s
    if end_s is not None:
        keep &= table.t_s <= end_s
    if keep.sum() < 10:
        raise InputError(f"{int(keep.sum())} ticks with a reading of target {node} in the "
                         "stretch: too few to fit a pattern", session.path)
    t = table.t_s[keep]
    heading, source = _headings(session, node, t, heading_file, turns)
    distance = table.distance_m[keep] if with_distance else None
    if distance is not None and not np.isfinite(distance).any():
        raise InputError("no camera distance in the stretch (fit-antenna needs the camera; a "
                         "spin in place does not)", session.path)
    tick = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    try:
        fit = fit_pattern(heading, rssi[keep], order,
                          effective_fraction=min(1.0, tick / DEFAULT_DECORRELATION_S),
                          distance_m=distance)
    except AntennaError as exc:
        raise InputError(str(exc), session.path) from None
    if fit.heading_span_deg < MIN_SPAN_DEG:
        raise InputError(f"the headings cover only {fit.heading_span_deg:.0f}° of the circle "
                         f"(at least {MIN_SPAN_DEG:.0f}° needed: turn the robot fully, twice)",
                         session.path)
    path = out or Path(session_dir) / ANTENNA_FILE
    write_antenna_file(path, fit, target=node, session=session.meta.name,
                       heading_source=source, turns=turns,
                       stretch_s=[float(t[0]), float(t[-1])],
                       distance_fitted=bool(with_distance))
    return AntennaCalibration(fit, node, source, path)
