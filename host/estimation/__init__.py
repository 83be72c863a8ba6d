"""Estimation: the filter and the evidence models it runs on (distance, heading)."""
