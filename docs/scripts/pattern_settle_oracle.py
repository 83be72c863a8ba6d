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

from host.evaluate.heading import EVAL_DAYS, TUNING_SEED_BASE, evaluate_session, make_session
from host.runtime.onnx_model import load_model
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
    edges = np.asarray(model.meta.bin_edges_m)
    print("| session | learner | MAE cm (× constant) | true p-p dB | p-p 5 min after the "
          "first turn / end dB | settled s after the first turn |")
    print("|---|---|---|---|---|---|")
    for k in range(sessions):
        s = make_session(load_scenario(None), EVAL_DAYS[k % len(EVAL_DAYS)],
                         TUNING_SEED_BASE + k, minutes)
        learners = {"posterior (EM, shipped)": {},
                    "true distance (oracle)": {
                        "believed_loss": oracle_loss(s.sim.ticks.distance_m, edges)},
                    "readings alone": {"believed_loss": lambda row, tracker, law: 0.0}}
        for name, how in learners.items():
            r = evaluate_session(model, s, ("heading",), **how)
            score = r.scores["heading"]
            print(f"| {s.name} | {name} | {score.mae_cm:.1f} "
                  f"({score.mae_cm / score.constant_mae_cm:.2f}) | {r.true_p2p_db:.1f} "
                  f"| {r.fitted_p2p_5min_db:.1f} / {r.fitted_p2p_db:.1f} "
                  f"| {r.settle_s:.0f} |")


if __name__ == "__main__":
    main()
