"""`python -m host.release.shipped`: rebuild the shipped model (models/lstm.onnx) from scratch.

Everything comes from what the repository can produce itself (`make model`):
1. eleven simulated furniture layouts (host.sim days 0-2, the testbed's, and 4-11, extra
   layouts of the same room), each recorded as four 30-minute sessions (the simulator's
   default length, long enough for the robot to cover the arena several times) with
   their own seeds, so the network sees many layouts and, per layout, several
   session-level radio levels and drifts instead of learning one session's RSSI levels;
2. a small LSTM (32, 64 cells; the paper's Table I has 64, 128) trained on them under
   the `loso` protocol with four groups: each fold holds out one session of every
   layout, so the pooled test folds are the honest "new session in a known room"
   figure; then the same recipe refitted on every session is the model shipped;
3. export with its parity check (python -m export), which also scores the constant-mean
   baseline on exactly the same folds;
4. five held-out layouts the model never saw (days 3 and 12-15), each recorded through
   the firmware SIL and replayed through host.infer, scored against the camera next
   to the constant baseline: what a user gets when the furniture moves;
5. the bundled demo recording (host/data/demo, `make demo-data`: a new session,
   seed 11, in trained layout day 0), scored the same way, with the spread of the
   predicted bins (a model collapsed onto one or two bins shows here).

The figures land in build/model/card.json, which models/README.md quotes.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

TRAIN_DAYS = (0, 1, 2, 4, 5, 6, 7, 8, 9, 10, 11)
# Sessions per training day, seeds 100 + 10 * day + k (k < SESSIONS_PER_DAY): never the
# demo's seed 11 nor a held-out seed 400 + day. One 20-minute session per layout made
# the network learn that session's absolute RSSI levels and collapse on a new session;
# several sessions per layout generalise to new sessions. Each is 30 minutes (issue 12):
# shorter sessions cover only part of the arena and, at 5 minutes, sampled an inverted
# RSSI-distance law along the robot's path.
SESSIONS_PER_DAY = 4
HELDOUT_DAYS = (3, 12, 13, 14, 15)  # layouts the model never sees; seed 400 + day
# The bundled demo (make demo-data): a new session, seed 11, in trained layout day 0.
DEMO_RECORDING = Path(__file__).resolve().parents[2] / "host" / "data" / "demo"
# The recipe (models/README.md, "Choices"): 32/64 cells tied the paper's 64/128 on new
# sessions and unseen layouts within the spread over seeds, at a quarter of the
# arithmetic per window; cosine decay steadied the last iterate. Four loso groups give
# folds that each hold out one session of every layout. One thread: the same weights on
# any machine.
TRAIN_ARGS = ["--model", "lstm", "--set", "cells=[32,64]", "--protocol", "loso",
              "--loso-groups", str(SESSIONS_PER_DAY), "--refit",
              "--iterations", "3000", "--batch-size", "256", "--lr", "1e-3",
              "--lr-schedule", "cosine", "--eval-every", "3000", "--seed", "0",
              "--threads", "1"]


def _simulate_days(data: Path, minutes: float) -> list[Path]:
    from host.sim.__main__ import main as sim_main

    out = []
    for day in TRAIN_DAYS:
        for k in range(SESSIONS_PER_DAY):
            d = data / f"day{day}_s{k}"
            rc = sim_main(["session", "--out", str(d), "--day", str(day), "--minutes",
                           str(minutes / SESSIONS_PER_DAY), "--seed", str(100 + 10 * day + k),
                           "--force"])
            if rc:
                raise RuntimeError(f"host.sim failed for day {day} session {k}")
            out.append(d)
    return out


def _bin_spread(bins: np.ndarray, n_classes: int) -> dict[str, Any]:
    """How many bins the model uses: a collapsed model puts nearly everything in one or two."""
    counts = np.bincount(bins, minlength=n_classes)
    share = np.sort(counts)[::-1] / max(1, len(bins))
    return {"distinct_bins": int((counts > 0).sum()), "top_bin_share": float(share[0]),
            "top2_share": float(share[:2].sum()),
            "bins_with_1pct": int((counts >= 0.01 * len(bins)).sum())}


def score_replay(onnx: Path, recording: Path, table: Path) -> dict[str, Any]:
    """Replay a recording through host.infer (--fast) and score it against its camera,
    the LSTM beside the constant prediction stored in the model, over the same ticks."""
    from host.infer.__main__ import main as infer_main
    from host.runtime.onnx_model import load_model

    meta = load_model(onnx).meta
    if meta.constant_prediction_m is None:
        raise RuntimeError(f"{onnx}: no constant_prediction_m in its metadata")
    if infer_main(["--onnx", str(onnx), "--replay", str(recording), "--fast", "--quiet",
                   "--out", str(table), "--force"]):
        raise RuntimeError(f"host.infer failed on {recording}")
    with open(table, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["distance_m"] and r["truth_m"]]
    est = np.array([float(r["distance_m"]) for r in rows])
    truth = np.array([float(r["truth_m"]) for r in rows])
    bins = np.array([int(r["bin"]) for r in rows])
    return {"n": len(rows), "lstm_mae_cm": float(np.mean(np.abs(est - truth)) * 100),
            "lstm_median_cm": float(np.median(np.abs(est - truth)) * 100),
            "constant_m": meta.constant_prediction_m,
            "constant_mae_cm": float(np.mean(np.abs(meta.constant_prediction_m - truth)) * 100),
            "bin_spread": _bin_spread(bins, meta.n_classes),
            "truth": "camera.csv distance (unfiltered), through SIL raw.bin and host.infer"}


def _held_out(onnx: Path, work: Path, minutes: float) -> dict[str, Any]:
    """Unseen layouts through the SIL and host.infer: the "furniture moved" figures."""
    from host.sim.sil_recording import simulate_recording

    days = {}
    for day in HELDOUT_DAYS:
        rec = simulate_recording(work / f"heldout_day{day}", day=day, minutes=minutes,
                                 seed=400 + day)
        days[str(day)] = score_replay(onnx, rec, work / f"heldout_day{day}_estimates.csv")
    n = sum(d["n"] for d in days.values())
    pooled = {key: sum(d[key] * d["n"] for d in days.values()) / n
              for key in ("lstm_mae_cm", "constant_mae_cm")}
    return {"days": list(HELDOUT_DAYS), "minutes": minutes, "seeds": "400 + day", "n": n,
            **pooled, "per_day": days}


def build(out: Path, work: Path, minutes: float, heldout_minutes: float) -> dict[str, Any]:
    from export.__main__ import export
    from host.train.__main__ import main as train_main

    timings: dict[str, float] = {}
    t0 = time.monotonic()
    data = work / "data"
    if data.exists():  # sessions from an older layout of this directory would join training
        shutil.rmtree(data)
    _simulate_days(data, minutes)
    timings["simulate_s"] = time.monotonic() - t0
    run = work / "run"
    t1 = time.monotonic()
    if train_main(["--data", str(data), *TRAIN_ARGS, "--out", str(run)]):
        raise RuntimeError("host.learning.training failed")
    timings["train_s"] = time.monotonic() - t1
    parity = export(run, out, data)
    from host.runtime.onnx_model import load_model

    metrics = load_model(out).meta.metrics  # the run's metrics + export's constant baseline
    card = {
        "train_days": list(TRAIN_DAYS), "minutes_per_day": minutes,
        "sessions_per_day": SESSIONS_PER_DAY,
        "train_args": TRAIN_ARGS, "parity": parity,
        "loso": {"lstm": {k: v for k, v in metrics.items() if k != "constant_baseline"},
                 "constant": metrics["constant_baseline"]},
        "constant_prediction_m": load_model(out).meta.constant_prediction_m,
    }
    card["held_out"] = _held_out(out, work, heldout_minutes)
    card["demo"] = score_replay(out, DEMO_RECORDING, work / "demo_estimates.csv")
    timings["total_s"] = time.monotonic() - t0
    card["timings"] = timings
    (work / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    return card


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m host.release.shipped", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("models/lstm.onnx"))
    p.add_argument("--work", type=Path, default=Path("build/model"),
                   help="simulated days, the training run, the held-out replay, card.json")
    p.add_argument("--minutes", type=float, default=120.0,
                   help="simulated minutes per training day (default %(default)s)")
    p.add_argument("--heldout-minutes", type=float, default=30.0,
                   help="minutes of each unseen layout (default %(default)s)")
    args = p.parse_args(argv)
    try:
        card = build(args.out, args.work, args.minutes, args.heldout_minutes)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    b, h = card["loso"], card["held_out"]
    print(f"parity: {card['parity']}")
    print(f"loso, {SESSIONS_PER_DAY} groups (days {card['train_days']}): LSTM MAE "
          f"{b['lstm']['mae_cm']['value']:.1f} cm, "
          f"constant {b['constant']['mae_cm']['value']:.1f} cm")
    for day, d in h["per_day"].items():
        print(f"held-out layout {day} via SIL + host.infer: LSTM MAE {d['lstm_mae_cm']:.1f} cm, "
              f"constant {d['constant_mae_cm']:.1f} cm ({d['n']} estimates)")
    print(f"held-out layouts {h['days']} pooled: LSTM MAE {h['lstm_mae_cm']:.1f} cm, "
          f"constant {h['constant_mae_cm']:.1f} cm ({h['n']} estimates)")
    d = card["demo"]
    print(f"bundled demo (day 0, new session seed 11) via SIL + host.infer: LSTM MAE "
          f"{d['lstm_mae_cm']:.1f} cm, constant {d['constant_mae_cm']:.1f} cm "
          f"({d['n']} estimates); bins used: {d['bin_spread']}")
    print(f"wrote {args.out} and {args.work / 'card.json'} in {card['timings']['total_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
