"""loso of the default recipe on DATA with the heading used, a variant of which windows
the folds read: `oracle` (held-out sessions corrected with their own labelled pattern: a
bound, not a product) or `free-train` (training sessions label-free too).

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
cfg = default_config(tick, protocol="loso", use_heading="on")
set_determinism(cfg.seed, cfg.threads)
w = make_windows(model_series(series, cfg), cfg.window)
if variant == "oracle":
    w = replace(w, x_label_free_dbm=w.x_dbm)
elif variant == "free-train":
    w = replace(w, x_dbm=w.x_label_free_dbm)
m = summarise(run_protocol(w, cfg, progress=False), cfg.seed)
Path(out).mkdir(parents=True, exist_ok=True)
(Path(out) / "metrics.json").write_text(json.dumps(m, default=float))
