"""The forward filter's settings as a model's metadata states them (the live estimator,
the held replay and the offline evaluations read them the same way)."""

from __future__ import annotations

from host.core.defaults import INTERVAL
from host.estimation.tracker import TrackSettings
from host.runtime.onnx_model import ModelMetadata


def track_settings(meta: ModelMetadata,
                   interval: float | None = None) -> tuple[TrackSettings, bool]:
    """The tracker's settings from a model's metadata, and whether they are calibrated."""
    t = meta.tracking or {}
    settings = TrackSettings(
        max_speed_mps=float(t.get("max_speed_mps") or TrackSettings().max_speed_mps),
        walk_m2ps=float(t.get("walk_m2ps") or 0.0),
        jump_rate_ps=float(t.get("walk_jump_rate_ps", TrackSettings().jump_rate_ps)),
        diffusion_m2ps=float(t.get("diffusion_m2ps") or 0.0),
        temperature=float(t.get("temperature") or 1.0),
        output_spread_m=float(t.get("output_spread_m") or 0.0),
        interval=float(interval or t.get("interval") or INTERVAL))
    return settings, "temperature" in t
