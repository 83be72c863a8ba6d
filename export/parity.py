"""Export's self-check: onnxruntime against PyTorch on real windows of RSSI."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from export.checkpoint import ExportError
from export.graph import RawRssiNetwork
from host.learning.dataset import SessionSeries
from host.runtime.onnx_model import INPUT_NAME, ModelMetadata

# Each logit may differ by this much times max(1, |logit|): float32 carries about seven
# digits, and a closed-form model's log-probabilities reach its floor, log(1e-30) = -69,
# where one part in 10^5 is already 7e-4 (the default recipe on two simulated sessions
# differed by 2.7e-4 there, 2.9e-5 of the logit; a network's logits stay within about 10).
MAX_LOGIT_DIFF = 1e-4
MIN_WINDOWS = 1000
# More windows than this add time, not confidence: take an even spread.
MAX_WINDOWS = 8192


@dataclass
class ParityReport:
    windows: int
    max_abs_logit_diff: float
    argmax_mismatches: int
    max_abs_distance_diff_m: float
    data: str
    # max |Δlogit| / max(1, |logit|): what the limit applies to (not stored in metadata)
    max_scaled_logit_diff: float = 0.0

    @property
    def passed(self) -> bool:
        return self.max_scaled_logit_diff <= MAX_LOGIT_DIFF and self.argmax_mismatches == 0

    def as_dict(self) -> dict[str, object]:
        stored = {k: v for k, v in asdict(self).items() if k != "max_scaled_logit_diff"}
        return {**stored, "tolerance": MAX_LOGIT_DIFF}

    def summary(self) -> str:
        return (f"{self.windows} windows from {self.data}: max |Δlogit| = "
                f"{self.max_abs_logit_diff:.2e}, {self.max_scaled_logit_diff:.2e} of "
                f"max(1, |logit|) (limit {MAX_LOGIT_DIFF:.0e}), argmax differs "
                f"on {self.argmax_mismatches}, max |Δdistance| = "
                f"{self.max_abs_distance_diff_m:.2e} m")


def load_series(data: Path, meta: ModelMetadata) -> list[SessionSeries]:
    """The sessions in `data`, prepared as training prepares them, in the model's node order."""
    from host.learning.dataset import load_sessions, prepare_session

    series = [prepare_session(s, heading=False) for s in load_sessions(data)]
    for s in series:
        if list(s.node_ids) != meta.node_ids:
            raise ExportError(f"{data}: session {s.name} has input nodes {list(s.node_ids)}, "
                              f"the model {meta.node_ids}")
    return series


def real_windows(series: list[SessionSeries], meta: ModelMetadata, data_label: str,
                 min_windows: int = MIN_WINDOWS, max_windows: int = MAX_WINDOWS) -> np.ndarray:
    """Raw-dBm windows (M, W, N) of the sessions, at most `max_windows` evenly spread."""
    from host.learning.dataset import make_windows

    x = make_windows(series, meta.window).x_dbm
    if len(x) < min_windows:
        raise ExportError(f"{data_label}: only {len(x)} complete windows, the parity check "
                          f"needs at least {min_windows}")
    if len(x) > max_windows:
        x = x[np.linspace(0, len(x) - 1, max_windows).astype(np.int64)]
    return np.ascontiguousarray(x, dtype=np.float32)


def check_parity(onnx_bytes: bytes, wrapped: RawRssiNetwork, windows: np.ndarray,
                 data_label: str) -> ParityReport:
    session = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    ort_logits, _, ort_distance, ort_bin = session.run(None, {INPUT_NAME: windows})
    with torch.no_grad():
        logits, _, distance, chosen = wrapped(torch.from_numpy(windows))
    # argmax is compared on PyTorch's logits so a tie-break cannot hide a real flip.
    diff = np.abs(ort_logits - logits.numpy())
    return ParityReport(
        windows=len(windows),
        max_abs_logit_diff=float(np.max(diff)),
        max_scaled_logit_diff=float(np.max(diff / np.maximum(1.0, np.abs(logits.numpy())))),
        argmax_mismatches=int(np.sum(ort_bin != chosen.numpy())),
        max_abs_distance_diff_m=float(np.max(np.abs(ort_distance - distance.numpy()))),
        data=data_label,
    )
