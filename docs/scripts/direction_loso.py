"""The default recipe under loso (0 s) on DATA, each held-out session's windows tracked by
the plain filter (as host.train scores it) and by the direction-aware filter
(host.estimation.direction, the network run once per shift), beside the constant (each
fold's training mean). No heading.

    PYTHONPATH=. python docs/scripts/direction_loso.py ../shared/datasets/sankhe2019
"""
import sys
from dataclasses import replace

import numpy as np

from host.estimation.direction import DirectionSettings, shifts_needed, track_directions
from host.estimation.tracker import stated_summary
from host.learning.adaptation import with_target_offset
from host.learning.config import default_config
from host.learning.dataset import make_windows
from host.learning.motion import track_motion
from host.learning.prediction import predict_probabilities
from host.learning.preparation import load_series, model_series
from host.learning.protocol import run_protocol
from host.learning.training import set_determinism

data = sys.argv[1]
series = load_series(data, default_config(0.12))
cfg = default_config(float(np.median([s.tick_s for s in series])), protocol="loso", refit=False,
                     use_heading="off")
set_determinism(cfg.seed, cfg.threads)
w = make_windows(model_series(series, cfg), cfg.window)
result = run_protocol(w, cfg, progress=False)
d = DirectionSettings()
pooled: dict[str, list[np.ndarray]] = {k: [] for k in ("plain", "direction", "constant",
                                                        "cov_plain", "cov_dir")}


def row(name: str, n: int, e: dict[str, np.ndarray], delta: str) -> str:
    c = 100 * e["constant"].mean()
    plain, aware = 100 * e["plain"].mean(), 100 * e["direction"].mean()
    return (f"| {name} | {n} | {c:.1f} | {plain:.1f} ({plain / c:.2f}, "
            f"{100 * e['cov_plain'].mean():.0f}) | {aware:.1f} ({aware / c:.2f}, "
            f"{100 * e['cov_dir'].mean():.0f}) | {delta} |")


print("| session | windows | constant MAE cm | plain MAE cm (x constant, 80 % coverage) "
      "| direction-aware MAE cm (x constant, coverage) | learned half-offset dB |")
print("|---|---|---|---|---|---|")
for f in result.folds:
    settings = replace(track_motion(cfg, w, f.split.train), temperature=f.temperature,
                       output_spread_m=f.output_spread_m, interval=cfg.interval)
    test = w.subset(f.split.test)
    evidence = {s: predict_probabilities(
        f.model, f.normaliser.apply(with_target_offset(test.x_dbm, s)))
        for s in shifts_needed(d)}
    constant = float(np.mean(w.y_m[f.split.train]))
    for sess in np.unique(test.session):
        idx = np.flatnonzero(test.session == sess)
        idx = idx[np.argsort(test.t_s[idx], kind="stable")]
        track = track_directions({k: v[idx] for k, v in evidence.items()}, test.t_s[idx],
                                 f.bins.edges, settings, d)
        st = stated_summary(track.posterior, f.bins.edges, settings)
        y = test.y_m[idx]
        e = {"plain": np.abs(f.y_pred_m[idx] - y),
             "direction": np.abs(np.asarray(st.distance_m) - y),
             "constant": np.abs(constant - y),
             "cov_plain": (f.lo_m[idx] <= y) & (y <= f.hi_m[idx]),
             "cov_dir": (np.asarray(st.lo_m) <= y) & (y <= np.asarray(st.hi_m))}
        for k, v in e.items():
            pooled[k].append(v)
        print(row(w.names[sess], len(idx), e, f"{float(track.delta_db[-1]):+.2f}"))
all_rows = {k: np.concatenate(v) for k, v in pooled.items()}
print(row("pooled", len(all_rows["plain"]), all_rows, ""))
