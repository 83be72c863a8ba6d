"""`python -m export --run RUN_DIR --out models/lstm.onnx`: a trained run to verified ONNX."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import onnx

from export.baseline import constant_baseline, stored_constant
from export.checkpoint import ExportError, ParityError, TrainedRun, load_run
from export.graph import RawRssiNetwork, to_onnx_bytes
from export.parity import MIN_WINDOWS, check_parity, load_series, real_windows
from host.core.cli import make_parser, positive_int, run_tool
from host.learning.checkpoint import CONFIG_FILE
from host.learning.dataset import SessionSeries, fingerprint
from host.runtime.onnx_model import load_model

TOOL = "export"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = make_parser(
        TOOL,
        "Export a training run's network to ONNX with its normalisation, "
                    "softmax and distance decision inside the graph and its metadata "
                    "(window, nodes, bins, data fingerprint, honest metrics) attached. "
                    "The export is checked against PyTorch on real windows before it is "
                    "written; a failed check writes nothing and exits 1. Bad input exits 2.")
    p.add_argument("--run", type=Path, required=True, help="training run directory "
                   "(holds checkpoint.json + weights.safetensors, written by python -m host.train)")
    p.add_argument("--out", type=Path, required=True, help="ONNX file to write")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.add_argument("--data", type=Path, default=None,
                   help="sessions for the parity check (default: the run's training data "
                        "from its config.json)")
    p.add_argument("--min-windows", type=positive_int, default=MIN_WINDOWS,
                   help="fewest real windows the parity check accepts")
    return p.parse_args(argv)


def _parity_data(run: TrainedRun, data: Path | None) -> Path:
    if data is not None:
        return data
    recorded = run.config.get("data")
    if not recorded:
        raise ExportError(f"{run.path}: config.json names no training data; pass --data")
    return Path(recorded)


def _attach_baseline(run: TrainedRun, series: list[SessionSeries]) -> None:
    """Put the constant baseline beside the model's metrics, when `data_dir` is provably
    the data the run was trained on (same fingerprint) and the run's config is known."""
    same_data = fingerprint(series) == run.meta.data_fingerprint
    if same_data and "protocol" in run.config:
        score = constant_baseline(series, run.config, stored_constant(run.path),
                                  run.path / CONFIG_FILE)
        run.meta.metrics = {**run.meta.metrics, "constant_baseline": score.metrics}
        run.meta.constant_prediction_m = score.prediction_m
    else:
        why = "the parity data is not the training data" if not same_data else "no config.json"
        print(f"export: note: no constant baseline stored ({why})", file=sys.stderr)


def _data_label(data_dir: Path) -> str:
    """The parity data as the model file names it: relative to the working directory
    where it lies below it (`build/model/data` for `make model`), so that the same
    command in another clone writes the same bytes; absolute otherwise."""
    try:
        return data_dir.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(data_dir)


def export(run_dir: Path, out: Path, data: Path | None = None,
           min_windows: int = MIN_WINDOWS) -> str:
    """Export and verify; returns the parity summary. Raises ExportError on any failure."""
    run = load_run(run_dir)
    wrapped = RawRssiNetwork(run.network, run.meta.norm_mean, run.meta.norm_std,
                             run.meta.bin_edges_m).eval()
    data_dir = _parity_data(run, data)
    series = load_series(data_dir, run.meta)
    windows = real_windows(series, run.meta, str(data_dir), min_windows=min_windows)
    _attach_baseline(run, series)
    graph = onnx.load_from_string(to_onnx_bytes(wrapped, run.meta.window, run.meta.n_nodes))
    report = check_parity(graph.SerializeToString(), wrapped, windows, _data_label(data_dir))
    if not report.passed:
        raise ParityError(f"parity check failed: {report.summary()}")
    run.meta.parity = report.as_dict()
    graph.doc_string = (f"{run.meta.model_name} distance model: raw RSSI dBm (batch, "
                        f"{run.meta.window}, {run.meta.n_nodes}) -> distance_m")
    onnx.helper.set_model_props(graph, run.meta.to_props())
    out.parent.mkdir(parents=True, exist_ok=True)
    # Written beside the target and renamed, so a failure never leaves half a model.
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".onnx.tmp")
    os.close(fd)
    try:
        onnx.save(graph, tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a model is meant to be shared
        load_model(tmp)  # the runtime's own checks, on exactly the bytes we ship
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return report.summary()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_tool(TOOL, lambda: _export(args))


def _export(args: argparse.Namespace) -> int:
    if args.out.exists() and not args.force:
        raise ExportError(f"{args.out}: exists (use --force to replace it)")
    summary = export(args.run, args.out, args.data, args.min_windows)
    print(f"parity ok: {summary}")
    print(f"wrote {args.out}; run it with `python -m host.infer --onnx {args.out}` "
          "(--replay SESSION or --port auto)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
