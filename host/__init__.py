"""The CCU side of the WiFi distance estimator: collect, simulate, train, infer."""

__version__ = "0.1.0"
