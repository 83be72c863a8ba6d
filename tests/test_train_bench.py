"""The training benchmark's iteration table, and the FLOP count it divides by (no timing
asserted: tests stay fast and deterministic)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from host.bench.train import main
from host.learning.models import build_model
from host.learning.pace import iteration_pace, lstm_products, training_flops

pytestmark = pytest.mark.slow  # the training benchmark


def test_the_iteration_table_names_the_bound(capsys: pytest.CaptureFixture) -> None:
    assert main(["--parts", "iterations", "--models", "fcn", "--iterations", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    header = next(line for line in out if line.startswith("architecture"))
    assert "GFLOP/it" in header and "matmul GFLOP/s" in header and "x bound" in header
    row = next(line for line in out if line.startswith("fcn (paper)")).split()
    assert float(row[4]) > 0 and float(row[5]) > 0  # GFLOP per iteration, seconds
    assert row[-2] in ("yes", "NO")


def test_the_kernel_table_times_the_lstm_three_ways_against_one_bound(
        capsys: pytest.CaptureFixture) -> None:
    assert main(["--parts", "kernels", "--iterations", "1", "--kernel-batch", "64"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert any(line.startswith("lstm (paper 64+128), batch 64") for line in out)
    for label in ("oneDNN fused LSTM (default)", "PyTorch's own LSTM kernels",
                  "bfloat16 autocast"):
        seconds, rate, ratio = (float(v) for v in
                                next(x for x in out if x.startswith(label)).split()[-3:])
        assert seconds > 0 and rate > 0 and ratio > 0
    assert any(line.startswith("bfloat16 matmul at the same threads:") for line in out)


def test_an_lstm_iteration_counts_its_recurrent_products() -> None:
    # the paper's LSTM (64 + 128 cells) at batch 1024: 2·4H(I+H) per step and layer,
    # 20 steps, forward and twice that backward, is 14.25 GFLOP before its FC head
    model = build_model("lstm", window=20, n_nodes=5, n_bins=30)
    x = np.zeros((1024, 20, 5), np.float32)
    recurrent = 3 * 1024 * 20 * 2 * 4 * (64 * (5 + 64) + 128 * (64 + 128))
    flops = training_flops(model, x, 30)
    assert recurrent < flops < recurrent * 1.01


def test_the_lstm_products_are_its_recurrent_flops_laid_out_by_shape() -> None:
    model = build_model("lstm", window=20, n_nodes=5, n_bins=30)
    products = lstm_products(model, 1024, 20)
    assert len(products) == 12 and {p.layer for p in products} == {0, 1}
    recurrent = 3 * 1024 * 20 * 2 * 4 * (64 * (5 + 64) + 128 * (64 + 128))
    assert sum(p.flops for p in products) == recurrent
    step = next(p for p in products if p.layer == 1 and p.name == "recurrent")
    assert (step.m, step.k, step.n, step.count) == (1024, 128, 512, 20)
    every = next(p for p in products if p.layer == 1 and p.name == "input projection")
    assert (every.m, every.k, every.n, every.count) == (20480, 64, 512, 1)


def test_the_product_table_sets_the_iteration_beside_its_products(
        capsys: pytest.CaptureFixture) -> None:
    assert main(["--parts", "products", "--iterations", "1", "--kernel-batch", "16"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line.split() for line in out if line[:5].strip() in ("0", "1")]
    assert len(rows) == 12 and all(float(r[-2]) > 0 and float(r[-1]) > 0 for r in rows)
    bound = next(line for line in out if line.startswith("dense bound"))
    assert "the products at their own shapes" in bound
    last = next(line for line in out if line.startswith("the iteration"))
    assert "x the bound" in last and "x its products" in last


def test_measuring_the_pace_leaves_the_random_stream_alone() -> None:
    model = build_model("fcn", window=20, n_nodes=5, n_bins=30)
    torch.manual_seed(3)
    expected = torch.rand(4)
    torch.manual_seed(3)
    pace = iteration_pace(model, np.zeros((64, 20, 5), np.float32), 30, 32, iterations=2)
    assert torch.equal(torch.rand(4), expected) and pace.seconds > 0 and pace.batch == 32


def test_a_kernel_batch_below_one_is_refused_in_one_line(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--parts", "kernels", "--kernel-batch", "0"])
    assert done.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--kernel-batch" in err[-1] and "Traceback" not in "\n".join(err)
