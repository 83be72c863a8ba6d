"""The layer contract of `make lint` (import-linter) holds, and breaks on an upward import."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # lint-imports in subprocesses over copies of the tree

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(LINT_IMPORTS), "--config", str(tree / "pyproject.toml")],
                          cwd=tree, env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)


@pytest.fixture()
def tree_copy(tmp_path: Path) -> Path:
    """The host and export packages and the contract, copied where they can be broken."""
    for package in ("host", "export"):
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "data"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


@pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter not installed")
def test_the_layer_contract_holds(tree_copy: Path) -> None:
    run = _lint(tree_copy)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "2 kept, 0 broken" in run.stdout


@pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter not installed")
@pytest.mark.parametrize(("module", "upward"), [
    ("host/core/session.py", "host.link.protocol"),        # core reaching up to the link
    ("host/link/ticks.py", "host.runtime.estimator"),      # link reaching up to runtime
    ("host/core/session.py", "host.estimation.tracker"),   # core reaching up to estimation
    ("host/estimation/tracker.py", "host.learning.metrics"),  # estimation reaching up to learning
    ("host/estimation/lag.py", "host.link.ticks"),         # estimation and link are independent
    ("host/learning/dataset.py", "host.runtime.onnx_model"),  # two siblings that are independent
    ("host/runtime/output.py", "host.infer.__main__"),     # runtime reaching up to a tool
    ("export/graph.py", "host.release.shipped"),           # export reaching up to a tool
])
def test_an_upward_import_breaks_the_contract(tree_copy: Path, module: str, upward: str) -> None:
    path = tree_copy / module
    path.write_text(path.read_text() + f"\nimport {upward}  # noqa: E402\n")
    run = _lint(tree_copy)
    assert run.returncode != 0 and "BROKEN" in run.stdout, run.stdout
    assert f"{module[:-3].replace('/', '.')} -> {upward}" in run.stdout


@pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter not installed")
def test_an_import_cycle_between_siblings_breaks_the_contract(tree_copy: Path) -> None:
    path = tree_copy / "host/learning/splits.py"  # metrics does not import splits...
    path.write_text(path.read_text() + "\nimport host.learning.metrics  # noqa: E402\n")
    path = tree_copy / "host/learning/metrics.py"  # ...until it does
    path.write_text(path.read_text() + "\nimport host.learning.splits  # noqa: E402\n")
    run = _lint(tree_copy)
    assert run.returncode != 0 and "BROKEN" in run.stdout, run.stdout
