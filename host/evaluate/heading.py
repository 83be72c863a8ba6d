"""Heading-aware tracking scored on simulated sessions it never saw (protocol `loso`).

    python -m host.evaluate --heading-sim --onnx models/lstm.onnx

Each session is a fresh simulated session (a layout and a board mount the model never
saw: the shipped recipe's held-out days, other seeds), replayed through the exported
model at its tick as host.infer would run it, once per variant:

- `plain`: the estimator as it ships, no heading;
- `heading`: the robot's heading known (the simulator's), the pattern g(heading)
  learned label-free from a flat start as the session runs (host.estimation.antenna
  OnlinePattern) and subtracted from the target's RSSI before the network;
- `heading-oracle`: the simulator's own heading term subtracted (a bound, not a
  product: what a perfect pattern would give);
- `direction`: no heading; the direction-aware tracker (host.estimation.direction).

Beside every MAE: the constant, the model's training mean (`constant_prediction_m`)
on the same rows, and the 80 % interval's coverage. Pooled figures weigh every row
alike. The pattern's settling: the first time, after the robot has turned, from which
the label-free peak-to-peak stays within 2 dB of the true one, where the true one is
the simulator's heading term fitted with the same harmonics over the whole session.

This scores the pipeline on the simulator: it does not prove accuracy on real data.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from host.estimation.antenna import (
    DEFAULT_ORDER,
    SETTLED_P2P_DB,
    HeadingPattern,
    OnlinePattern,
    fit_pattern,
)
from host.learning.dataset import DEFAULT_KERNEL, median_filter
from host.runtime.held_replay import replay_held
from host.runtime.onnx_model import DistanceModel
from host.sim.generate import MAIN_TARGET_ID, SimResult, _motion_for, rng_for, simulate
from host.sim.motion import make_trajectory
from host.sim.radio import draw_antenna
from host.sim.scenario import Scenario

PROTOCOL = "loso"
# The shipped recipe's held-out layouts (models/recipes/shipped.json), with seeds it never
# used, so that both the layout and the mount are new to the model.
EVAL_DAYS = (3, 12, 13, 14, 15)
EVAL_SEED_BASE = 700
# Sessions the settings of the label-free pattern were chosen on: other seeds.
TUNING_SEED_BASE = 900
VARIANTS = ("plain", "heading", "heading-oracle", "direction")


@dataclass(frozen=True)
class HeadingSession:
    """One simulated session with what the evaluation needs beside the recording."""

    name: str
    sim: SimResult
    heading_deg: np.ndarray  # (T,) the robot's heading at each tick
    antenna_db: np.ndarray  # (T,) the simulator's heading term in the target's RSSI
    target_column: int


def simulated_heading(scenario: Scenario, sim: SimResult, seed: int,
                      minutes: float) -> tuple[np.ndarray, np.ndarray]:
    """(heading°, the true heading term dB) at every tick of `sim`'s main target: the
    trajectory and antenna that host.sim.generate drew for it, drawn again from the same
    seeds."""
    duration = minutes * 60.0
    k, node = next((k, n) for k, n in enumerate(scenario.targets)
                   if n.node_id == sim.meta.extra["truth_target"])
    traj = make_trajectory(_motion_for(scenario.motion, k), duration,
                           rng_for(seed, "motion", node.node_id))
    t = sim.truth_t
    heading = traj.heading_deg(t)
    xy = traj.position(t)
    r = scenario.radio
    bearing = np.arctan2(scenario.wap[1] - xy[:, 1], scenario.wap[0] - xy[:, 0])
    antenna = draw_antenna(r.target_antenna_ripple_db,
                           rng_for(scenario.hardware_seed, "antenna", node.node_id))
    mount = (float(rng_for(seed, "antenna-mount", node.node_id).uniform(0.0, 2.0 * np.pi))
             if r.target_mount_per_session else 0.0)
    return heading, antenna.gain_db(np.radians(heading) - bearing - mount)


def make_session(scenario: Scenario, day: int, seed: int, minutes: float) -> HeadingSession:
    sim = simulate(scenario, day_index=day, minutes=minutes, seed=seed,
                   name=f"day{day}-seed{seed}")
    heading, antenna = simulated_heading(scenario, sim, seed, minutes)
    column = sim.ticks.node_ids.index(sim.meta.extra.get("truth_target", MAIN_TARGET_ID))
    return HeadingSession(sim.meta.name, sim, heading, antenna, column)


def label_free_correction(t_s: np.ndarray, heading_deg: np.ndarray, rssi_dbm: np.ndarray,
                          pattern: OnlinePattern, every_s: float = 1.0
                          ) -> tuple[np.ndarray, list[tuple[float, HeadingPattern]]]:
    """The target's RSSI with the online pattern's g subtracted, causally (each reading
    corrected by the pattern of the readings before it), and (t, the pattern) every
    `every_s` seconds."""
    out = np.array(rssi_dbm, dtype=np.float64)
    history: list[tuple[float, HeadingPattern]] = []
    next_t = -np.inf
    for i, (t, h, y) in enumerate(zip(t_s, heading_deg, rssi_dbm, strict=True)):
        if not np.isfinite(y):
            continue
        out[i] = pattern.correct(float(h), float(y))
        pattern.update(float(t), float(h), float(y))
        if t >= next_t:
            history.append((float(t), pattern.pattern()))
            next_t = t + every_s
    return out, history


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
