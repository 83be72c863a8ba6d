"""The network wrapped for deployment (raw dBm in, distance out) and its ONNX export."""

from __future__ import annotations

import io
import warnings

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from host.runtime.onnx_model import INPUT_NAME, OUTPUT_NAMES

OPSET = 17


class RawRssiNetwork(nn.Module):
    """A trained classifier with its input normalisation and its decision baked in.

    forward(rssi_dbm (B, W, N)) -> logits, probabilities (B, classes), distance_m (B,)
    and bin (B,). The distance is the centre of the most probable bin: the rule the
    training metrics were computed with, so the shipped numbers describe this output.
    """

    mean: torch.Tensor  # buffers, registered in __init__
    std: torch.Tensor
    centres: torch.Tensor

    def __init__(self, network: nn.Module, norm_mean: npt.ArrayLike, norm_std: npt.ArrayLike,
                 bin_edges_m: npt.ArrayLike) -> None:
        super().__init__()
        self.network = network
        n = len(np.asarray(norm_mean))
        self.register_buffer("mean", torch.tensor(norm_mean, dtype=torch.float32).view(1, 1, n))
        self.register_buffer("std", torch.tensor(norm_std, dtype=torch.float32).view(1, 1, n))
        edges = np.asarray(bin_edges_m, dtype=np.float64)
        centres = (edges[:-1] + edges[1:]) / 2
        self.register_buffer("centres", torch.tensor(centres, dtype=torch.float32))

    def forward(self, rssi_dbm: torch.Tensor) -> tuple[torch.Tensor, ...]:
        logits = self.network((rssi_dbm - self.mean) / self.std)
        probabilities = torch.softmax(logits, dim=-1)
        chosen = torch.argmax(logits, dim=-1)
        return logits, probabilities, self.centres[chosen], chosen


def to_onnx_bytes(model: RawRssiNetwork, window: int, n_nodes: int) -> bytes:
    """Serialise with a dynamic batch; the TorchScript exporter where torch still has it.

    It maps nn.LSTM onto ONNX's LSTM operator directly; the dynamo exporter (the
    fallback) does too, but takes several times longer.
    """
    model.eval()
    example = torch.full((2, window, n_nodes), -60.0)
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        # The exporter warns about its own deprecation and about LSTM batch sizes;
        # parity is checked numerically afterwards, which is what matters.
        warnings.simplefilter("ignore")
        try:
            # the TorchScript exporter writes to a file object too; the stubs say a path
            torch.onnx.export(model, (example,), buffer,  # type: ignore[arg-type]
                              dynamo=False, opset_version=OPSET,
                              dynamic_axes={name: {0: "batch"}
                                            for name in (INPUT_NAME, *OUTPUT_NAMES)},
                              input_names=[INPUT_NAME], output_names=list(OUTPUT_NAMES))
        except (TypeError, RuntimeError):  # a torch without the TorchScript exporter
            buffer = io.BytesIO()
            program = torch.onnx.export(
                model, (example,), dynamo=True, opset_version=max(OPSET, 18),
                dynamic_shapes={"rssi_dbm": {0: torch.export.Dim("batch")}},
                input_names=[INPUT_NAME], output_names=list(OUTPUT_NAMES))
            if program is None:  # only without a file does the dynamo exporter return one
                raise RuntimeError("the dynamo ONNX exporter returned no program") from None
            program.save(buffer)  # type: ignore[arg-type]  # a file object works; stubs: a path
    return buffer.getvalue()
