"""The calibration of a protocol's folds: each fold's stated interval and probability
fitted on the other folds' held-out windows, and the values shipped with the model.

Where the target is heading-corrected and the filter is on, a held-out session's filter
also weighs the path-loss law of its label-free corrected reading (cfg.heading_law),
with the temperature, looseness and blur chosen without it: what the live estimator
does with a heading in force and the model's stored calibration, so that the fold
scores what `host.infer` states. (Live, the pattern is learned against the filter's
posterior; the folds' reading is corrected by the pattern learned from the readings
alone, the same the network's input was corrected with.)"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from host.estimation.tracker import TrackSettings, posterior_summary, stated_summary
from host.learning.calibration import (
    FoldEvidence,
    choose_tracking,
    cross_fit,
    temper,
    window_nll,
)
from host.learning.motion import motion_metadata, track_motion
from host.learning.results import FoldResult, ProtocolResult

# A blend's ridge weight, chosen with the tracker's calibration on held-out folds
BLEND_WEIGHT_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)


def calibrate(result: ProtocolResult, jobs: int = 1) -> None:
    """Fit the calibration on held-out folds (cross-fitted per fold) and fill each fold's
    stated interval and probability. Untracked: a window temperature. With cfg.track the
    estimate becomes the tracked one, and the evidence temperature, the output blur, for
    a composing walk its looseness and, for a blend, its mixing weight are chosen
    together on the filter's held-out output
    (host.learning.calibration.choose_tracking, its filters over the folds `jobs` at a
    time)."""
    cfg, ws = result.config, result.windows
    usable = [f for f in result.folds if f.probabilities is not None and len(f.split.test)]
    if not usable:
        return
    evidence = [FoldEvidence(_probabilities(f), ws.y_m[f.split.test], ws.t_s[f.split.test],
                             ws.session[f.split.test], f.bins.edges) for f in usable]
    window_t, shipped_t = cross_fit([window_nll(e) for e in evidence])
    shipped_out, shipped_weight, shipped_loose = 0.0, None, 1.0
    # where the folds weigh the path-loss law: each fold's held-out corrected readings
    free = ws.target_free_dbm if cfg.track and cfg.heading_law else None
    readings = None if free is None else [free[f.split.test] for f in usable]
    if cfg.track:
        blended = all(f.components is not None for f in usable)
        weights = BLEND_WEIGHT_GRID if blended else (None,)
        options = [[e if w is None else replace(e, probabilities=_mixed(f, w))
                    for w in weights] for f, e in zip(usable, evidence, strict=True)]
        motions = [track_motion(cfg, ws, f.split.train) for f in usable]
        choices, shipped, posts = choose_tracking(options, motions, cfg.interval, jobs=jobs,
                                                  law_dbm=readings)
        shipped_t, shipped_out = shipped.temperature, shipped.spread_bins
        shipped_weight, shipped_loose = weights[shipped.weight], shipped.looseness
    for k, (f, e) in enumerate(zip(usable, evidence, strict=True)):
        if cfg.track:
            ch = choices[k]
            f.temperature, f.blend_weight = ch.temperature, weights[ch.weight]
            f.walk_looseness = ch.looseness
            f.probabilities = options[k][ch.weight].probabilities
            if f.blend_weight is not None:
                f.model.set_mixing_weight(f.blend_weight)
                if cfg.adapt_method != "offset" or not len(f.split.adapt):
                    # the unfiltered arg-max of the same mixture (metrics_untracked)
                    f.raw_pred_m = f.bins.centre(f.probabilities.argmax(axis=1))
            f.output_spread_m = ch.spread_bins * f.bins.width_m
            s = stated_summary(posts[k], e.edges_m,
                               TrackSettings(output_spread_m=f.output_spread_m,
                                             interval=cfg.interval))
            f.y_pred_m, f.confidence = s.distance_m, s.probability
        else:
            f.temperature = window_t[k]
            p = temper(e.probabilities, window_t[k])
            s = posterior_summary(p, e.edges_m, cfg.interval)
            f.confidence = p[np.arange(len(p)), f.bins.label(f.y_pred_m)]
        f.lo_m, f.hi_m = s.lo_m, s.hi_m
    if shipped_weight is not None and result.final.model.capabilities.mixture:
        result.final.model.set_mixing_weight(shipped_weight)
    result.calibration = {
        "interval": cfg.interval,
        "temperature": shipped_t,  # the filter's evidence T when tracked
        "output_spread_m": shipped_out * result.final.bins.width_m,
        **motion_metadata(track_motion(cfg, ws, result.final.split.train), shipped_loose),
        "tracked": cfg.track,
        "fitted_on": f"held-out windows of {len(usable)} {cfg.protocol} fold(s), "
                     f"{sum(len(e.y_m) for e in evidence)} windows",
    }
    if shipped_weight is not None:
        result.calibration["blend_ridge_weight"] = shipped_weight
    if readings is not None:
        result.calibration["held_out_path_loss"] = True  # the folds weighed the law


def _probabilities(fold: FoldResult) -> np.ndarray:
    """A usable fold's test probabilities (calibrate keeps only folds that have them)."""
    assert fold.probabilities is not None
    return fold.probabilities


def _mixed(fold: FoldResult, weight: float) -> np.ndarray:
    """A mixture's test probabilities at `weight` from its components'."""
    assert fold.components is not None
    first, second = fold.components
    return np.asarray(fold.model.mix(first, second, weight))
