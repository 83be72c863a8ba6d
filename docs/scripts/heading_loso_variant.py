"""loso of the default recipe on DATA with the heading used, a variant of which windows
the folds read: `oracle` (held-out sessions corrected with their own labelled pattern, in
the network's input and in the path-loss law's reading: a bound, not a product) or
`free-train` (training sessions label-free too).

    PYTHONPATH=. python docs/scripts/heading_loso_variant.py DATA oracle|free-train OUT
    python docs/scripts/loso_sessions.py OUT
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.learning.config import default_config
from host.learning.dataset import make_windows
from host.learning.preparation import load_series, model_series
from host.learning.protocol import run_protocol, summarise
from host.learning.training import set_determinism

data, variant, out = sys.argv[1:4]
series = load_series(data, default_config(0.12))
tick = float(np.median([s.tick_s for s in series]))
cfg = default_config(tick, heading=True, protocol="loso", use_heading="on")
set_determinism(cfg.seed, cfg.threads)
prepared = model_series(series, cfg)
w = make_windows(prepared, cfg.window)
if variant == "oracle":
    labelled = np.full(len(w), np.nan)  # each window's reading minus its labelled pattern
    for k, (raw, s) in enumerate(zip(series, prepared, strict=True)):
        mine = w.session == k
        heading = raw.heading_deg[w.end_tick[mine]]
        gain = s.pattern.pattern.gain_db(heading)
        labelled[mine] = np.where(np.isfinite(heading),
                                  raw.rssi_dbm[w.end_tick[mine], 0] - gain, np.nan)
    w = replace(w, x_label_free_dbm=w.x_dbm, target_free_dbm=labelled)
elif variant == "free-train":
    w = replace(w, x_dbm=w.x_label_free_dbm)
m = summarise(run_protocol(w, cfg, progress=False), cfg.seed)
Path(out).mkdir(parents=True, exist_ok=True)
(Path(out) / "metrics.json").write_text(json.dumps(m, default=float))
