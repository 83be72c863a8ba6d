"""Heading-aware tracking scored on simulated sessions it never saw (protocol `loso`).

    python -m host.evaluate --heading-sim --onnx models/lstm.onnx

Each session is a fresh simulated session (a layout and a board mount the model never
saw: the shipped recipe's held-out days, other seeds), replayed through the exported
model at its tick as host.infer would run it, once per variant:

- `plain`: the estimator without heading;
- `heading`: the robot's heading known (the simulator's), the pattern g(heading)
  learned label-free from a flat start as the session runs (host.estimation.antenna
  OnlinePattern, fitted to the reading with the filter's belief of the distance's
  part added back: EM), the network reading the RSSI as it was trained on (g in it)
  and the filter also weighing the path-loss law of the heading-corrected reading,
  its level and spread learned label-free against its own posterior
  (host.estimation.path_loss): what host.infer does with a heading source and a model
  not trained on corrected input (host.estimation.heading_track.track_heading);
- `heading-oracle`: the same with the simulator's own heading term in place of the
  learned pattern (a bound, not a product: what a perfect pattern would give);
- `heading-input`: g learned from the readings alone (the distance term left in the
  residual) and subtracted from the network's input instead, no path-loss law (what
  the estimator did before; what it still does for a network trained on corrected
  input, whose metadata says heading_corrected);
- `direction`: no heading; the direction-aware tracker (host.estimation.direction).

Beside every MAE: the constant, the model's training mean (`constant_prediction_m`)
on the same rows, and the 80 % interval's coverage. Pooled figures weigh every row
alike. The pattern's settling: the first time, after the robot has turned, from which
the label-free peak-to-peak stays within 2 dB of the true one, where the true one is
the simulator's heading term fitted with the same harmonics over the whole session.

This scores the pipeline on the simulator: it does not prove accuracy on real data.
The tables that show these scores are host.evaluate.heading_report's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from host.core.session import TickTable
from host.estimation.antenna import DEFAULT_ORDER, SETTLED_P2P_DB, HeadingPattern, fit_pattern
from host.estimation.direction import DirectionSettings, shifts_needed, track_directions
from host.estimation.heading_term import HeadingTerm
from host.estimation.heading_track import (
    BelievedLoss,
    corrected_column,
    posterior_loss,
    track_heading,
    track_with_path_loss,
)
from host.estimation.model_input import in_force
from host.estimation.tracker import segment_starts, stated_summary
from host.learning.dataset import DEFAULT_KERNEL, median_filter
from host.runtime.held_replay import (
    WindowProbabilities,
    held_input,
    replay_held,
    window_probabilities,
)
from host.runtime.onnx_model import DistanceModel
from host.runtime.track_settings import track_settings
from host.sim.generate import MAIN_TARGET_ID, SimResult, arrival_direction, simulate
from host.sim.radio import draw_antenna
from host.sim.scenario import Scenario

PROTOCOL = "loso"
# The shipped recipe's held-out layouts (models/recipes/shipped.json), with seeds it never
# used, so that both the layout and the mount are new to the model.
EVAL_DAYS = (3, 12, 13, 14, 15)
EVAL_SEED_BASE = 700
# Sessions the settings of the label-free pattern were chosen on: other seeds.
TUNING_SEED_BASE = 900
VARIANTS = ("plain", "heading", "heading-oracle", "heading-input", "direction")


@dataclass(frozen=True)
class HeadingSession:
    """One simulated session with what the evaluation needs beside the recording."""

    name: str
    sim: SimResult
    heading_deg: np.ndarray  # (T,) the robot's heading at each tick
    antenna_db: np.ndarray  # (T,) the simulator's heading term in the target's RSSI
    target_column: int


def make_session(scenario: Scenario, day: int, seed: int, minutes: float) -> HeadingSession:
    sim = simulate(scenario, day_index=day, minutes=minutes, seed=seed,
                   name=f"day{day}-seed{seed}")
    target = sim.meta.extra.get("truth_target", MAIN_TARGET_ID)
    return HeadingSession(sim.meta.name, sim, sim.truth_heading_deg[target],
                          sim.truth_antenna_db[target], sim.ticks.node_ids.index(target))


@dataclass
class VariantScore:
    """One variant on one session: per-row absolute errors and interval hits."""

    abs_err_m: np.ndarray
    constant_abs_err_m: np.ndarray
    covered: np.ndarray
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def mae_cm(self) -> float:
        return 100 * float(np.mean(self.abs_err_m))

    @property
    def constant_mae_cm(self) -> float:
        return 100 * float(np.mean(self.constant_abs_err_m))


def score_replay(model: DistanceModel, session: HeadingSession, target_rssi: np.ndarray,
                 kernel: int = DEFAULT_KERNEL) -> VariantScore:
    """Replay the session with the target column replaced by `target_rssi`."""
    table = session.sim.ticks
    rssi = np.array(table.rssi_dbm, dtype=np.float32)
    rssi[:, session.target_column] = target_rssi
    est = replay_held(model, table.t_s, rssi, table.node_ids)
    truth = median_filter(table.distance_m, kernel)[est.row]
    ok = np.isfinite(truth) & np.isfinite(est.distance_m)
    truth, estimate = truth[ok], est.distance_m[ok]
    lo, hi = est.lo_m[ok], est.hi_m[ok]
    constant = float(model.meta.constant_prediction_m or np.nan)
    return VariantScore(np.abs(estimate - truth), np.abs(constant - truth),
                        (lo <= truth) & (truth <= hi))


def _scored(model: DistanceModel, session: HeadingSession, row: np.ndarray,
            distance: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            kernel: int = DEFAULT_KERNEL) -> VariantScore:
    """Per-tick estimates (at the recording's rows `row`) against the camera's truth."""
    truth = median_filter(session.sim.ticks.distance_m, kernel)[row]
    ok = np.isfinite(truth) & np.isfinite(distance)
    constant = float(model.meta.constant_prediction_m or np.nan)
    return VariantScore(np.abs(distance[ok] - truth[ok]), np.abs(constant - truth[ok]),
                        (lo[ok] <= truth[ok]) & (truth[ok] <= hi[ok]))


def score_path_loss(model: DistanceModel, session: HeadingSession,
                    windows: WindowProbabilities, corrected_dbm: np.ndarray) -> VariantScore:
    """The network's windows of the session as recorded, filtered with the path-loss
    law of `corrected_dbm` (T,), the target's heading-corrected reading at every tick,
    as host.estimation.heading_track steps it."""
    meta = model.meta
    settings, _ = track_settings(meta)
    edges = np.asarray(meta.bin_edges_m)
    fresh = segment_starts(windows.row)
    track = track_with_path_loss(windows.probabilities[fresh], windows.t_s[fresh],
                                 corrected_dbm[windows.row[fresh]], edges, settings)
    return _stated_score(model, session, windows, fresh, track.posterior)


def score_heading(model: DistanceModel, session: HeadingSession,
                  windows: WindowProbabilities, heard_t_s: np.ndarray,
                  history: list[tuple[float, HeadingPattern]],
                  believed_loss: BelievedLoss = posterior_loss) -> VariantScore:
    """The network's windows of the session as recorded, the pattern learned label-free
    against the filter's posterior (or `believed_loss`, a study's alternative) and the
    path-loss law of the corrected reading, as the live estimator steps them
    (host.estimation.heading_track.track_heading); `history` gets the pattern every
    second."""
    meta = model.meta
    settings, _ = track_settings(meta)
    edges = np.asarray(meta.bin_edges_m)
    table = session.sim.ticks
    fresh = segment_starts(windows.row)
    track = track_heading(windows.t_s[fresh], windows.row[fresh],
                          windows.probabilities[fresh], heard_t_s, session.heading_deg,
                          table.rssi_dbm[:, session.target_column], edges, settings,
                          HeadingTerm(), history=history, believed_loss=believed_loss)
    return _stated_score(model, session, windows, fresh, track.posterior)


def _stated_score(model: DistanceModel, session: HeadingSession,
                  windows: WindowProbabilities, fresh: np.ndarray,
                  posterior: np.ndarray) -> VariantScore:
    """The filter's statement at every tick (a held tick: the last fresh one's)."""
    meta = model.meta
    settings, _ = track_settings(meta)
    stated = stated_summary(posterior, np.asarray(meta.bin_edges_m), settings)
    latest = in_force(fresh, np.arange(len(windows.row)))
    return _scored(model, session, windows.row, *(np.asarray(a)[latest] for a in (
        stated.distance_m, stated.lo_m, stated.hi_m)))


@dataclass(frozen=True)
class TickEstimates:
    """The direction-aware filter's statement at every tick with a complete window."""

    row: np.ndarray  # the recording's row in force
    distance_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray
    delta_db: float  # the learned half-offset at the end


def direction_estimates(model: DistanceModel, t_s: np.ndarray, rssi_dbm: np.ndarray,
                        node_ids: tuple[int, ...],
                        direction: DirectionSettings | None = None) -> TickEstimates:
    """The direction-aware filter (no heading) over a recording held at the model's tick,
    the network run once per shift of the target's centred RSSI it needs."""
    meta = model.meta
    d = direction or DirectionSettings()
    inp = held_input(meta, t_s, rssi_dbm, node_ids)
    evidence = {}
    windows = None
    for shift in shifts_needed(d):
        moved = inp.held.copy()
        moved[:, meta.target_column] += np.float32(shift)
        windows = window_probabilities(model, replace(inp, held=moved))
        evidence[shift] = windows.probabilities
    assert windows is not None
    fresh = segment_starts(windows.row)
    settings, _ = track_settings(meta)
    edges = np.asarray(meta.bin_edges_m)
    track = track_directions({k: v[fresh] for k, v in evidence.items()}, windows.t_s[fresh],
                             edges, settings, d)
    stated = stated_summary(track.posterior, edges, settings)
    latest = in_force(fresh, np.arange(len(windows.row)))
    distance, lo, hi = (np.asarray(a)[latest] for a in (stated.distance_m, stated.lo_m,
                                                         stated.hi_m))
    return TickEstimates(windows.row, distance, lo, hi, float(track.delta_db[-1]))


def score_direction(model: DistanceModel, session: HeadingSession,
                    direction: DirectionSettings | None = None,
                    kernel: int = DEFAULT_KERNEL) -> VariantScore:
    """The direction-aware filter over a simulated session, scored at every tick."""
    table = session.sim.ticks
    est = direction_estimates(model, table.t_s, table.rssi_dbm, table.node_ids, direction)
    truth = median_filter(table.distance_m, kernel)[est.row]
    ok = np.isfinite(truth) & np.isfinite(est.distance_m)
    constant = float(model.meta.constant_prediction_m or np.nan)
    return VariantScore(np.abs(est.distance_m[ok] - truth[ok]), np.abs(constant - truth[ok]),
                        (est.lo_m[ok] <= truth[ok]) & (truth[ok] <= est.hi_m[ok]),
                        {"delta_db": est.delta_db})


def direction_on_recording(model: DistanceModel, table: TickTable,
                           kernel: int = DEFAULT_KERNEL) -> dict[str, VariantScore]:
    """Plain and direction-aware filters on a recording, each recorded row scored once, by
    the estimate of the last tick it was in force (as host.evaluate --onnx scores)."""
    plain = replay_held(model, table.t_s, table.rssi_dbm, table.node_ids)
    aware = direction_estimates(model, table.t_s, table.rssi_dbm, table.node_ids)
    truth_all = median_filter(table.distance_m, kernel)
    constant = float(model.meta.constant_prediction_m or np.nan)
    out = {}
    for name, row, distance, lo, hi in (("plain", plain.row, plain.distance_m, plain.lo_m,
                                         plain.hi_m),
                                        ("direction", aware.row, aware.distance_m, aware.lo_m,
                                         aware.hi_m)):
        last = np.flatnonzero(np.append(np.diff(row) != 0, True))
        truth = truth_all[row[last]]
        est, lo_, hi_ = distance[last], lo[last], hi[last]
        ok = np.isfinite(truth) & np.isfinite(est)
        out[name] = VariantScore(np.abs(est[ok] - truth[ok]), np.abs(constant - truth[ok]),
                                 (lo_[ok] <= truth[ok]) & (truth[ok] <= hi_[ok]),
                                 {"delta_db": aware.delta_db})
    return out


def true_pattern(session: HeadingSession, order: int = DEFAULT_ORDER) -> HeadingPattern:
    """The simulator's heading term as the same harmonics see it over the whole session."""
    return fit_pattern(session.heading_deg, session.antenna_db, order).pattern


def first_turn_s(t_s: np.ndarray, heading_deg: np.ndarray, min_change_deg: float = 45.0
                 ) -> float:
    """The first time the heading differs from the first by more than min_change_deg."""
    change = np.abs((heading_deg - heading_deg[0] + 180.0) % 360.0 - 180.0)
    turned = np.flatnonzero(change > min_change_deg)
    return float(t_s[turned[0]]) if len(turned) else float("nan")


def settle_time_s(history: Sequence[tuple[float, HeadingPattern]], truth: HeadingPattern,
                  tolerance_db: float = SETTLED_P2P_DB) -> float:
    """The first time from which the fitted peak-to-peak stays within tolerance of the true
    pattern's, both read over the headings visited so far."""
    t = np.array([h[0] for h in history])
    err = np.array([abs(p.peak_to_peak_db() - replace(truth, support_deg=p.support_deg)
                        .peak_to_peak_db()) for _, p in history])
    bad = np.flatnonzero(err > tolerance_db)
    if not len(bad):
        return float(t[0])
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < len(t) else float("nan")


VariantFn = Callable[[DistanceModel, HeadingSession], VariantScore]


@dataclass
class SessionReport:
    """Every variant on one session, and the label-free pattern's settling."""

    name: str
    scores: dict[str, VariantScore]
    true_p2p_db: float
    fitted_p2p_db: float  # at the end of the session
    fitted_p2p_5min_db: float  # five minutes after the first turn
    first_turn_s: float
    settle_s: float  # from which the fitted peak-to-peak stays within 2 dB; NaN: never
    heading_term_std_db: float


def evaluate_session(model: DistanceModel, session: HeadingSession,
                     variants: Sequence[str] = VARIANTS,
                     believed_loss: BelievedLoss = posterior_loss) -> SessionReport:
    """Every variant on the session, and how the label-free pattern settled (the
    heading variant's pattern, learned against `believed_loss`)."""
    table = session.sim.ticks
    target = table.rssi_dbm[:, session.target_column].astype(np.float64)
    heard = table.t_s - table.age_s[:, session.target_column]
    history: list[tuple[float, HeadingPattern]] = []
    windows = window_probabilities(model, held_input(model.meta, table.t_s, table.rssi_dbm,
                                                     table.node_ids))
    scores: dict[str, VariantScore] = {}
    for name in variants:
        if name == "plain":
            scores[name] = score_replay(model, session, target)
        elif name == "heading":
            scores[name] = score_heading(model, session, windows, heard, history,
                                         believed_loss)
        elif name == "heading-oracle":
            scores[name] = score_path_loss(model, session, windows,
                                           target - session.antenna_db)
        elif name == "heading-input":
            corrected = corrected_column(heard, session.heading_deg, target, HeadingTerm())
            scores[name] = score_replay(model, session,
                                        np.where(np.isfinite(corrected), corrected, target))
        elif name == "direction":
            scores[name] = score_direction(model, session)
    if not history:  # the heading variant not run: the pattern as the network input learns it
        corrected_column(heard, session.heading_deg, target, HeadingTerm(), history)
    truth = true_pattern(session)
    turn = first_turn_s(table.t_s, session.heading_deg)
    times = np.array([h[0] for h in history])

    def fitted_at(t: float) -> float:
        if not np.isfinite(t):
            return float("nan")
        i = min(int(np.searchsorted(times, t)), len(history) - 1)
        return history[i][1].peak_to_peak_db()

    return SessionReport(session.name, scores, truth.peak_to_peak_db(),
                         history[-1][1].peak_to_peak_db(), fitted_at(turn + 300.0), turn,
                         settle_time_s(history, truth) - turn, float(np.std(session.antenna_db)))


def run_heading_evaluation(model: DistanceModel, scenario: Scenario, sessions: int = 5,
                           minutes: float = 30.0, seed_base: int = EVAL_SEED_BASE,
                           variants: Sequence[str] = VARIANTS,
                           progress: Callable[[str], None] | None = None
                           ) -> list[SessionReport]:
    """`sessions` fresh sessions over EVAL_DAYS (cycled), each scored on every variant."""
    reports = []
    for k in range(sessions):
        day = EVAL_DAYS[k % len(EVAL_DAYS)]
        session = make_session(scenario, day, seed_base + k, minutes)
        reports.append(evaluate_session(model, session, variants))
        if progress is not None:
            progress(session.name)
    return reports


@dataclass(frozen=True)
class BoardsStudy:
    """The heading term of a target made of `boards` boards on one robot, fused."""

    boards: int
    std_db: float  # mean over draws of the fused heading term's std over the session
    p2p_db: float  # mean over draws of its peak to peak (1st to 99th percentile)
    ratio: float  # std against one board's


def boards_study(scenario: Scenario, sessions: Sequence[HeadingSession],
                 board_counts: Sequence[int] = (1, 2, 4), draws: int = 200,
                 seed: int = 0) -> list[BoardsStudy]:
    """How much fusing boards that face different ways shrinks the heading term: each
    board its own antenna (drawn as the simulator draws one) mounted 360°/k apart from
    the next, the whole set at a random mount; the target's RSSI the mean of the
    boards' (dB). Over the sessions' own headings and bearings."""
    r = scenario.radio
    rng = np.random.default_rng(seed)
    angles = []
    for s in sessions:
        xy = s.sim.truth_xy[s.sim.meta.extra["truth_target"]]
        bearing = arrival_direction(scenario, xy, r.target_antenna_bearing_weight)
        angles.append((np.radians(s.heading_deg) - bearing)[::20])  # 1 s apart
    out = []
    one = None
    for k in board_counts:
        stds, p2ps = [], []
        for _ in range(draws):
            a = angles[int(rng.integers(len(angles)))]
            mount = rng.uniform(0, 2 * np.pi)
            term = np.zeros(len(a))
            for b in range(k):
                antenna = draw_antenna(r.target_antenna_ripple_db,
                                       r.target_antenna_second_share, rng)
                term += antenna.gain_db(a - mount - 2 * np.pi * b / k) / k
            stds.append(float(np.std(term)))
            p2ps.append(float(np.percentile(term, 99) - np.percentile(term, 1)))
        std = float(np.mean(stds))
        one = std if one is None else one
        out.append(BoardsStudy(k, std, float(np.mean(p2ps)), std / one))
    return out
