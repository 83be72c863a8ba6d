"""Benchmarks: `python -m host.bench NAME` runs host/bench/NAME.py and prints a table."""
