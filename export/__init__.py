"""Export a trained distance network to ONNX for the CCU (`python -m export --help`).

The exported graph takes raw RSSI in dBm and carries its own preprocessing
(the training run's per-node normalisation) and postprocessing (softmax, the
chosen bin and its distance), plus the metadata `host.runtime.onnx_model` checks, so a
runtime needs nothing but the .onnx file. Every export verifies itself against
PyTorch on real windows before it is written.
"""
