"""Live inference on the CCU: `python -m host.infer --onnx models/lstm.onnx` (see __main__)."""
