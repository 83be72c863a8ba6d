"""What holds the label-free pattern back: the pattern learned against the filter's
posterior (what ships: the EM step, its posterior mean of the law's loss added back to
each reading), given the true distance's part of each reading instead (an oracle: the
camera's distance in the law's own level and exponent), and from the readings alone
(nothing added back), on the tuning sessions of host.evaluate.heading
(seeds from TUNING_SEED_BASE, never the evaluation seeds).

    PYTHONPATH=. python docs/scripts/pattern_settle_oracle.py [SESSIONS] [MINUTES]
"""
import sys
from pathlib import Path

import numpy as np

from host.estimation.heading_term import HeadingTerm
from host.estimation.heading_track import track_heading
from host.evaluate.heading import (
    EVAL_DAYS,
    TUNING_SEED_BASE,
    _stated_score,
    first_turn_s,
    make_session,
    settle_time_s,
    true_pattern,
)
from host.runtime.held_replay import held_input, window_probabilities
from host.runtime.onnx_model import load_model
from host.runtime.track_settings import track_settings
from host.sim.scenario import load_scenario


def oracle_loss(distance_m: np.ndarray, edges: np.ndarray):
    """The law's loss at the bin of the camera's distance (0 until the law is warm)."""
    bins = np.clip(np.searchsorted(edges, distance_m) - 1, 0, len(edges) - 2)

    def loss(row, tracker, law):
        if not (law.warm and np.isfinite(distance_m[row])):
            return 0.0
        onehot = np.zeros(len(edges) - 1)
        onehot[bins[row]] = 1.0
        return law.loss_db(onehot)
    return loss


def main() -> None:
    sessions = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    minutes = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    model = load_model(Path("models/lstm.onnx"), threads=1)
    settings, _ = track_settings(model.meta)
    edges = np.asarray(model.meta.bin_edges_m)
    print("| session | learner | MAE cm (× constant) | true p-p dB | p-p 5 min after the "
          "first turn / end dB | settled s after the first turn |")
    print("|---|---|---|---|---|---|")
    for k in range(sessions):
        s = make_session(load_scenario(None), EVAL_DAYS[k % len(EVAL_DAYS)],
                         TUNING_SEED_BASE + k, minutes)
        table = s.sim.ticks
        windows = window_probabilities(model, held_input(model.meta, table.t_s,
                                                         table.rssi_dbm, table.node_ids))
        fresh = np.flatnonzero(np.append(True, np.diff(windows.row) != 0))
        heard = table.t_s - table.age_s[:, s.target_column]
        turn = first_turn_s(table.t_s, s.heading_deg)
        truth = true_pattern(s)
        learners = {"posterior (EM, shipped)": None,
                    "true distance (oracle)": oracle_loss(table.distance_m, edges),
                    "readings alone": lambda row, tracker, law: 0.0}
        for name, loss in learners.items():
            history: list = []
            track = track_heading(windows.t_s[fresh], windows.row[fresh],
                                  windows.probabilities[fresh], heard, s.heading_deg,
                                  table.rssi_dbm[:, s.target_column], edges, settings,
                                  HeadingTerm(), history=history, believed_loss=loss)
            score = _stated_score(model, s, windows, fresh, track.posterior)
            times = np.array([h[0] for h in history])
            at_5 = history[min(int(np.searchsorted(times, turn + 300.0)), len(history) - 1)]
            print(f"| {s.name} | {name} | {score.mae_cm:.1f} "
                  f"({score.mae_cm / score.constant_mae_cm:.2f}) | {truth.peak_to_peak_db():.1f} "
                  f"| {at_5[1].peak_to_peak_db():.1f} / {history[-1][1].peak_to_peak_db():.1f} "
                  f"| {settle_time_s(history, truth) - turn:.0f} |")


if __name__ == "__main__":
    main()
