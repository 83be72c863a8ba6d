"""host.evaluate: every protocol × model × baseline, constant beside each row, resumable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support.sessions import write_synthetic_session

from host.evaluate.__main__ import main

pytestmark = pytest.mark.slow  # trains every model of host.evaluate


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    for k in range(2):
        write_synthetic_session(root / f"day{k}", n_ticks=400, seed=k)
    return root


def test_report_covers_every_protocol_model_and_baseline(data_dir: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    out, js = tmp_path / "report.md", tmp_path / "rows.json"
    argv = ["--data", str(data_dir), "--models", "fcn", "--iterations", "3", "--batch-size",
            "64", "--threads", "1", "--quiet", "--out", str(out), "--json", str(js)]
    assert main(argv) == 0
    rows = json.loads(js.read_text())
    seen = {(r["session"], r["protocol"], r["model"]) for r in rows}
    for session in ("day0", "day1"):
        for protocol in ("paper", "blocked"):
            for model in ("fcn", "constant", "pathloss", "knn", "ridge"):
                assert (session, protocol, model) in seen
    assert ("all sessions", "loso", "fcn") in seen
    report = out.read_text()
    for protocol in ("paper", "blocked", "loso"):
        assert f"Protocol `{protocol}`" in report
    assert "constant MAE cm (same windows)" in report
    fcn_rows = [line for line in report.splitlines() if "| fcn |" in line]
    assert fcn_rows and all(line.rstrip().endswith("] |") for line in fcn_rows)
    assert "93.94" in report  # the paper's Table II stands beside ours

    # a rerun reuses every row instead of retraining
    capsys.readouterr()
    assert main(argv) == 0
    assert json.loads(js.read_text()) == rows


def test_unknown_model_iterations_is_an_error(data_dir: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    assert main(["--data", str(data_dir), "--model-iterations", "gpt=3"]) == 2
    assert capsys.readouterr().err.startswith("host.evaluate: error:")


def test_the_constant_row_and_a_models_own_constant_are_one_score_over_the_same_folds(
        data_dir: Path) -> None:
    """host.train's "constant" beside a model and host.evaluate's constant row come from
    the one fold-scoring function on the same folds, so they are the same numbers."""
    from host.learning.config import TrainConfig
    from host.learning.dataset import load_sessions, make_windows, prepare_session
    from host.learning.evaluation import RowKey, baseline_rows, model_key
    from host.learning.protocol import run_protocol, summarise

    series = [prepare_session(s) for s in load_sessions(data_dir / "day0")]
    cfg = TrainConfig(model="fcn", protocol="blocked", iterations=2, batch_size=32, threads=1)
    metrics = summarise(run_protocol(make_windows(series, cfg.window), cfg, progress=False))
    row = baseline_rows(series, "blocked", cfg.window, cfg.seed, 0.0, ["constant"], "day0")[0]
    assert row["metrics"] == metrics["constant"]
    key = model_key(cfg, "day0", row["fingerprint"])
    assert key.constant() == RowKey.of(row) and "lr" not in row and key.lr == cfg.lr
