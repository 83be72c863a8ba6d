"""An exported distance model (ONNX) and the metadata it carries, loaded and checked.

`python -m export` writes the file; `host.infer` and the benchmarks read it
through `load_model`. The file is the whole contract between the two: the
graph takes raw RSSI in dBm, shape (batch, window, nodes), normalises inside,
and returns logits, class probabilities, the predicted bin and its distance;
everything else a runtime needs (node order and roles, tick period, bin edges,
where the model came from and how good it honestly is) is in the model's
metadata_props, described by `ModelMetadata`.

A file that is not such a model is refused with a `ModelError` whose message
is one line, before any data is read.
"""

from __future__ import annotations

import json
import os
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from host.core.errors import InputError, WifiDistanceError, one_line
from host.core.limits import (
    BINS_MAX,
    DISTANCE_MAX_M,
    NODES_MAX,
    TICK_MAX_S,
    TICK_MIN_S,
    WINDOW_MAX_ROWS,
)
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET, ROLES
from host.estimation.model_input import ModelInput

METADATA_FORMAT = 1
INPUT_NAME = "rssi_dbm"
OUTPUT_NAMES = ("logits", "probabilities", "distance_m", "bin")
# How the graph turns class probabilities into metres (see export/graph.py).
DISTANCE_RULE = "centre of the most probable bin"

# Plausible windows for the smoke run that proves the graph executes and answers what
# its metadata says: near, middling and far levels, and seeded noise over the chip's range.
_SMOKE_RSSI_DBM = (-35.0, -60.0, -85.0)
# The forward filter's settings (metadata `tracking`): each must lie in its range.
TRACKING_RANGES = {  # key: (low, high, low allowed)
    "max_speed_mps": (0.0, 20.0, False),  # faster than a sprinter is no walking target
    "walk_m2ps": (0.0, 100.0, False),
    "diffusion_m2ps": (0.0, 100.0, False),
    "temperature": (0.0, 1e4, False),
    "walk_jump_rate_ps": (0.0, 100.0, True),
    "interval": (0.0, 1.0, False),  # a probability: 7 would be a "700 %" interval
    "output_spread_m": (0.0, DISTANCE_MAX_M, True),
}
REFERENCE_SETTLE_MAX_S = 3600.0  # the references' level: an hour at most


class ModelError(WifiDistanceError, ValueError):
    """A model file that cannot be used; str() is a one-line reason."""


@dataclass
class ModelMetadata:
    """What the runtime needs to know about an exported model (its metadata_props)."""

    window: int  # ticks per input window (W)
    node_ids: list[int]  # input column order (N); column 0 is the target
    node_roles: list[str]  # "target" / "reference", same order
    tick_s: float  # period of the ticks the model was trained on
    bin_edges_m: list[float]  # class boundaries in metres (classes + 1 values)
    model_name: str
    data_fingerprint: str  # of the training data (from the checkpoint)
    protocol: str  # evaluation protocol of `metrics` (paper / blocked / loso)
    metrics: dict[str, Any]  # honest held-out metrics, baseline included
    norm_mean: list[float]  # per-node normalisation, also baked into the graph
    norm_std: list[float]
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)  # torch, onnx, package, ...
    parity: dict[str, Any] = field(default_factory=dict)  # export's ORT-vs-PyTorch check
    # What the constant baseline predicts (training mean distance, metres): host.infer
    # scores it live beside the model. None only in files exported before it was stored.
    constant_prediction_m: float | None = None
    distance_rule: str = DISTANCE_RULE
    format: int = METADATA_FORMAT
    # The forward filter's settings and the calibration fitted on held-out folds
    # (max_speed_mps, walk_m2ps, temperature, output_spread_m, interval, fitted_on);
    # empty in files exported before it was stored: those run uncalibrated (T = 1), and
    # say so. diffusion_m2ps is the smeared random walk, walk_m2ps the composing one
    # (host.estimation.tracker); with neither the filter uses the older box of max_speed_mps.
    tracking: dict[str, Any] = field(default_factory=dict)
    # How the graph's input is made from the nodes' RSSI (host.estimation.model_input):
    # each link minus its running mean, or minus the references' level over the first
    # reference_settle_s, the reference columns zeroed. One record, props key
    # "model_input"; files exported before it was one carry its three fields flat.
    model_input: ModelInput = field(default_factory=ModelInput)
    # True: the network was trained on the target's RSSI minus the robot's heading term
    # g(heading) (host.learning.heading): give it a heading source (host.infer
    # --heading-from, a board's gyro), whose pattern is learned label-free as it runs.
    heading_corrected: bool = False

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_classes(self) -> int:
        return len(self.bin_edges_m) - 1

    @property
    def target_column(self) -> int:
        return self.node_roles.index(ROLE_TARGET)

    @property
    def reference_ids(self) -> list[int]:
        return [i for i, r in zip(self.node_ids, self.node_roles, strict=True)
                if r == ROLE_REFERENCE]

    def bin_centres_m(self) -> np.ndarray:
        edges = np.asarray(self.bin_edges_m, dtype=np.float64)
        return (edges[:-1] + edges[1:]) / 2

    def to_props(self) -> dict[str, str]:
        """metadata_props are strings: scalars as text, everything else as JSON."""
        return {key: value if isinstance(value, str) else json.dumps(value, sort_keys=True)
                for key, value in asdict(self).items()}

    @classmethod
    def from_props(cls, props: dict[str, str]) -> ModelMetadata:
        required = [name for name, f in cls.__dataclass_fields__.items()
                    if f.default is MISSING and f.default_factory is MISSING]
        missing = [name for name in required if name not in props]
        if missing:
            raise ModelError(f"model metadata is missing {', '.join(missing)} "
                             "(not exported by `python -m export`?)")
        values: dict[str, Any] = {}
        for name, f in cls.__dataclass_fields__.items():
            if name not in props:
                continue
            text = props[name]
            try:
                values[name] = text if f.type == "str" else json.loads(text)
            except json.JSONDecodeError:
                raise ModelError(f"model metadata {name!r} is not valid JSON: "
                                 f"{one_line(text, 60)!r}") from None
        values["model_input"] = _input_record(values, props)
        meta = cls(**values)
        meta.validate()
        return meta

    def _check_types(self) -> None:
        """Every field of the JSON type it must have (metadata comes from a file)."""
        def is_num(v: Any) -> bool:
            return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)

        for name in ("model_name", "data_fingerprint", "protocol", "distance_rule"):
            if not isinstance(getattr(self, name), str):
                raise ModelError(f"model metadata {name} is not a string")
        for name in ("metrics", "model_kwargs", "versions", "parity"):
            if not isinstance(getattr(self, name), dict):
                raise ModelError(f"model metadata {name} is a "
                                 f"{type(getattr(self, name)).__name__}, expected an object")
        if not isinstance(self.node_ids, list) or not all(
                isinstance(i, int) and not isinstance(i, bool) and i >= 0
                for i in self.node_ids):
            raise ModelError(f"model metadata node_ids {one_line(self.node_ids, 60)} is not "
                             "a list of node ids")
        if not isinstance(self.node_roles, list) or not all(
                isinstance(r, str) for r in self.node_roles):
            raise ModelError("model metadata node_roles is not a list of strings")
        for name in ("bin_edges_m", "norm_mean", "norm_std"):
            value = getattr(self, name)
            if not isinstance(value, list) or not all(is_num(v) for v in value):
                raise ModelError(f"model metadata {name} is not a list of finite numbers")
        if any(v <= 0 for v in self.norm_std):
            raise ModelError("model metadata norm_std holds a value <= 0")
        if isinstance(self.window, bool) or isinstance(self.tick_s, bool):
            raise ModelError("model metadata window / tick_s must be numbers")
        if not (is_num(self.tick_s) or not isinstance(self.tick_s, (int, float))):
            raise ModelError(f"model metadata tick_s={self.tick_s!r} is not finite")

    def validate(self) -> None:
        self._check_types()
        if not isinstance(self.format, int) or self.format > METADATA_FORMAT:
            raise ModelError(f"model metadata format {self.format!r} is newer than this "
                             f"tool's {METADATA_FORMAT}")
        if not isinstance(self.window, int) or self.window < 1:
            raise ModelError(f"model metadata window={self.window!r} is not a positive integer")
        if len(self.node_ids) != len(self.node_roles) or not self.node_ids:
            raise ModelError(f"model metadata has {len(self.node_ids)} node ids but "
                             f"{len(self.node_roles)} roles")
        if self.node_roles.count(ROLE_TARGET) != 1 or any(
                r not in ROLES for r in self.node_roles):
            raise ModelError(f"model metadata node_roles {self.node_roles} must hold exactly "
                             "one 'target' and otherwise 'reference'")
        if self.window > WINDOW_MAX_ROWS or self.n_nodes > NODES_MAX:
            raise ModelError(f"model metadata window={self.window} x {self.n_nodes} nodes is "
                             f"more than {WINDOW_MAX_ROWS} x {NODES_MAX}")
        edges = np.asarray(self.bin_edges_m, dtype=np.float64)
        if edges.ndim != 1 or len(edges) < 2 or not np.all(np.diff(edges) > 0):
            raise ModelError("model metadata bin_edges_m must be strictly increasing metres")
        if edges[0] < 0 or edges[-1] > DISTANCE_MAX_M or len(edges) > BINS_MAX + 1:
            raise ModelError(f"model metadata bin_edges_m: {len(edges) - 1} bins over "
                             f"{edges[0]:g}-{edges[-1]:g} m, expected at most {BINS_MAX} "
                             f"within 0-{DISTANCE_MAX_M:g} m")
        if not _in_range(self.tick_s, TICK_MIN_S, TICK_MAX_S, True):
            raise ModelError(f"model metadata tick_s={self.tick_s!r} is not a tick of "
                             f"{TICK_MIN_S:g}-{TICK_MAX_S:g} s")
        c = self.constant_prediction_m
        if c is not None and not _in_range(c, 0.0, DISTANCE_MAX_M, False):
            raise ModelError(f"model metadata constant_prediction_m={c!r} is not a positive "
                             "distance in metres")
        if not isinstance(self.tracking, dict):
            raise ModelError("model metadata tracking is not a JSON object")
        for key, (low, high, low_ok) in TRACKING_RANGES.items():
            v = self.tracking.get(key)
            if v is not None and not (_in_range(v, low, high, low_ok)):
                raise ModelError(f"model metadata tracking.{key}={v!r} is outside "
                                 f"{'[' if low_ok else '('}{low:g}, {high:g}]")
        if not isinstance(self.model_input, ModelInput):
            raise ModelError("model metadata model_input is not an input record")
        r = self.model_input.reference_settle_s
        if not _in_range(r, 0.0, REFERENCE_SETTLE_MAX_S, True):
            raise ModelError(f"model metadata model_input.reference_settle_s={r!r} is not a "
                             f"number of seconds in 0-{REFERENCE_SETTLE_MAX_S:g}")
        flags = {"model_input.running_centre": self.model_input.running_centre,
                 "model_input.zero_references": self.model_input.zero_references,
                 "heading_corrected": self.heading_corrected}
        for name, value in flags.items():
            if not isinstance(value, bool):
                raise ModelError(f"model metadata {name}={value!r} is not true or false")
        try:
            self.model_input.validate()
        except InputError as exc:
            raise ModelError(f"model metadata: {exc}") from None
        for name in ("norm_mean", "norm_std"):
            if len(getattr(self, name)) != self.n_nodes:
                raise ModelError(f"model metadata {name} has {len(getattr(self, name))} "
                                 f"values for {self.n_nodes} nodes")


def _input_record(values: dict[str, Any], props: dict[str, str]) -> ModelInput:
    """The model's input record (ModelInput.from_file_fields): `values` holds the parsed
    `model_input` where the file has one; a file exported before it was one record has
    its fields flat in `props`."""
    found = {"model_input": values["model_input"]} if "model_input" in values else {}
    for f in fields(ModelInput):
        if f.name in props:
            try:
                found[f.name] = json.loads(props[f.name])
            except json.JSONDecodeError:
                raise ModelError(f"model metadata {f.name}: not valid JSON") from None
    try:
        return ModelInput.from_file_fields(found)
    except InputError as exc:
        raise ModelError(f"model metadata {exc}") from None


def _in_range(v: Any, low: float, high: float, low_ok: bool) -> bool:
    """A finite number (not a bool) in [low, high] ((low, high] without low_ok)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        return False
    return (low <= v if low_ok else low < v) and v <= high


@dataclass(frozen=True)
class Prediction:
    """The model's answer for a batch of windows (one row per window)."""

    probabilities: np.ndarray  # (B, classes) float32
    distance_m: np.ndarray  # (B,) float32
    bin: np.ndarray  # (B,) int64

    @property
    def confidence(self) -> np.ndarray:
        """Probability of the chosen bin."""
        return self.probabilities[np.arange(len(self.bin)), self.bin]


def default_threads() -> int:
    """ORT intra-op threads for big batches: every core (a tick's batch is one matmul chain)."""
    return max(1, os.cpu_count() or 1)


# Below this batch size a second thread costs more in hand-over than it saves, so small
# batches (a lab's one or few targets) run on a single-threaded session of the same model.
SMALL_BATCH = 32


class DistanceModel:
    """An exported model ready to run: `predict(rssi_dbm (B, W, N)) -> Prediction`."""

    def __init__(self, path: Path, meta: ModelMetadata, session: Any,
                 small_session: Any | None = None) -> None:
        self.path = path
        self.meta = meta
        self._session = session
        self._small_session = small_session or session
        self.calls = 0  # onnxruntime runs so far (one per tick, whatever the targets)

    def predict(self, rssi_dbm: np.ndarray) -> Prediction:
        rssi = np.ascontiguousarray(rssi_dbm, dtype=np.float32)
        expected = (self.meta.window, self.meta.n_nodes)
        if rssi.ndim != 3 or rssi.shape[1:] != expected:
            raise ValueError(f"windows have shape {rssi.shape}, model wants (B, *{expected})")
        self.calls += 1
        session = self._small_session if len(rssi) <= SMALL_BATCH else self._session
        _, probabilities, distance, bins = session.run(list(OUTPUT_NAMES), {INPUT_NAME: rssi})
        return Prediction(probabilities=probabilities, distance_m=distance, bin=bins)


def _read_onnx(path: Path) -> Any:
    import onnx

    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    try:
        model = onnx.load(str(path))
    except Exception as exc:  # onnx raises DecodeError, ValueError, ... for junk
        raise ModelError(f"{path}: not an ONNX model ({one_line(exc, 120)})") from None
    try:
        onnx.checker.check_model(model)
    except Exception as exc:
        raise ModelError(f"{path}: invalid ONNX graph ({one_line(exc, 160)})") from None
    return model


def _dims(value_info: Any) -> list[int | str]:
    shape = value_info.type.tensor_type.shape
    return [d.dim_value if d.HasField("dim_value") else (d.dim_param or "?")
            for d in shape.dim]


def _check_signature(path: Path, model: Any, meta: ModelMetadata) -> None:
    import onnx

    inputs = {i.name: i for i in model.graph.input}
    if INPUT_NAME not in inputs or len(inputs) != 1:
        raise ModelError(f"{path}: model inputs are {sorted(inputs)}, expected only "
                         f"{INPUT_NAME!r} (raw RSSI in dBm)")
    rssi = inputs[INPUT_NAME]
    if rssi.type.tensor_type.elem_type != onnx.TensorProto.FLOAT:
        raise ModelError(f"{path}: input {INPUT_NAME!r} is not float32")
    dims = _dims(rssi)
    if len(dims) != 3 or dims[1:] != [meta.window, meta.n_nodes] or isinstance(dims[0], int):
        raise ModelError(f"{path}: input shape {dims} does not match the metadata "
                         f"(batch, window={meta.window}, nodes={meta.n_nodes}) with a "
                         "dynamic batch")
    outputs = [o.name for o in model.graph.output]
    missing = [name for name in OUTPUT_NAMES if name not in outputs]
    if missing:
        raise ModelError(f"{path}: model lacks output(s) {', '.join(missing)}")
    prob_dims = _dims(next(o for o in model.graph.output if o.name == "probabilities"))
    if len(prob_dims) != 2 or prob_dims[1] != meta.n_classes:
        raise ModelError(f"{path}: probabilities shape {prob_dims} does not match "
                         f"{meta.n_classes} bins in the metadata")


def _smoke_windows(meta: ModelMetadata) -> np.ndarray:
    shape = (meta.window, meta.n_nodes)
    rng = np.random.default_rng(0)
    levels = [np.full(shape, level) for level in _SMOKE_RSSI_DBM]
    return np.stack(levels + [rng.uniform(-90.0, -30.0, shape)]).astype(np.float32)


def _smoke_run(path: Path, model: DistanceModel) -> None:
    """Run the graph on a few synthetic windows: a model that loads but cannot execute,
    answers no probabilities, or answers distances other than its metadata's bin centres
    (edges scaled or shifted, a graph that says 0 m) is refused here."""
    meta = model.meta
    windows = _smoke_windows(meta)
    try:
        pred = model.predict(windows)
    except Exception as exc:
        raise ModelError(f"{path}: model fails to run ({one_line(exc, 160)})") from None
    p = np.asarray(pred.probabilities, dtype=np.float64)
    if p.shape != (len(windows), meta.n_classes) or not np.isfinite(p).all() or (
            (p < -1e-6) | (p > 1 + 1e-6)).any() or not np.allclose(p.sum(axis=1), 1,
                                                                   atol=1e-3):
        raise ModelError(f"{path}: probabilities are not finite probabilities over "
                         f"{meta.n_classes} bins (a NaN normalisation inside the graph?)")
    if np.ptp(p, axis=0).max() < 1e-6:  # onnxruntime's LSTM turns NaN into numbers
        raise ModelError(f"{path}: the graph gives the same probabilities for windows "
                         "from -85 to -35 dBm: its output does not depend on its input (a NaN "
                         "normalisation inside the graph?)")
    bins = np.asarray(pred.bin, dtype=np.int64)
    if bins.shape != (len(windows),) or ((bins < 0) | (bins >= meta.n_classes)).any() or (
            p[np.arange(len(bins)), bins] < p.max(axis=1) - 1e-6).any():
        raise ModelError(f"{path}: output bin is not the most probable class")
    centres = meta.bin_centres_m()[bins]
    distance = np.asarray(pred.distance_m, dtype=np.float64)
    if distance.shape != centres.shape or not np.allclose(distance, centres, rtol=1e-4,
                                                          atol=1e-4):
        k = int(np.argmax(~np.isclose(distance, centres, rtol=1e-4, atol=1e-4))) if (
            distance.shape == centres.shape) else 0
        raise ModelError(f"{path}: model metadata bin_edges_m does not match the graph: it "
                         f"answers {float(np.ravel(distance)[k]):.4g} m for bin {bins[k]}, "
                         f"whose centre in the metadata is {centres[k]:.4g} m")
    model.calls = 0


def _session(ort: Any, blob: bytes, threads: int) -> Any:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # Idle ORT threads would spin between ticks, taking the CPU the collector and the
    # camera tracker need on the same 2-core CCU; blocking costs a few microseconds.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.log_severity_level = 3  # ORT's warnings are not the user's business
    return ort.InferenceSession(blob, options, providers=["CPUExecutionProvider"])


def load_model(path: Path | str, threads: int | None = None) -> DistanceModel:
    """Load and check an exported model; `ModelError` (one line) if it is not usable."""
    import onnxruntime as ort

    path = Path(path)
    model = _read_onnx(path)
    props = {p.key: p.value for p in model.metadata_props}
    try:
        meta = ModelMetadata.from_props(props)
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:  # a field of the wrong shape for its use
        raise ModelError(f"{path}: model metadata unusable ({one_line(exc, 120)})") from None
    _check_signature(path, model, meta)
    threads = threads or default_threads()
    blob = model.SerializeToString()
    try:
        session = _session(ort, blob, threads)
        small = _session(ort, blob, 1) if threads > 1 else None
    except Exception as exc:
        raise ModelError(f"{path}: onnxruntime cannot load it ({one_line(exc, 160)})") from None
    loaded = DistanceModel(path, meta, session, small)
    _smoke_run(path, loaded)
    return loaded
