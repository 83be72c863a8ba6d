"""How far the label-free pattern a held-out session is corrected with (learned causally
from a flat start, as live) is from the one fitted on its camera labels, over the first
and the last third of the session.

    PYTHONPATH=. python docs/scripts/pattern_error.py SESSION [SESSION ...]
"""

import sys

import numpy as np

from host.estimation.heading_term import HeadingTerm, label_free_corrected
from host.learning.config import TrainConfig
from host.learning.heading import correct_target
from host.learning.preparation import load_series

for directory in sys.argv[1:]:
    (s,) = load_series(directory, TrainConfig())
    if s.heading_deg is None or s.heard_t_s is None:
        print(f"{s.name}: no camera heading")
        continue
    term = HeadingTerm()
    causal = s.rssi_dbm[:, 0] - label_free_corrected(s.heard_t_s, s.heading_deg,
                                                     s.rssi_dbm[:, 0], term)
    fit = correct_target(s.name, s.heading_deg, s.heard_t_s, s.rssi_dbm[:, 0],
                         s.distance_m, s.tick_s).fit
    labelled = fit.pattern.gain_db(s.heading_deg)
    ok = np.flatnonzero(np.isfinite(labelled) & np.isfinite(s.distance_m))
    n = len(ok)
    for part, rows in (("first third", ok[: n // 3]), ("last third", ok[2 * n // 3:])):
        rms = float(np.sqrt(np.mean((causal[rows] - labelled[rows]) ** 2)))
        print(f"{s.name} {part}: label-free minus labelled g {rms:.2f} dB RMS "
              f"(labelled g's std {labelled[rows].std():.2f} dB)")
    print(f"{s.name}: peak to peak at the end, label-free {term.pattern.peak_to_peak_db():.1f} "
          f"dB, labelled {fit.pattern.peak_to_peak_db():.1f} dB")
