"""Helpers the test modules share (fixtures built on them are in tests/conftest.py)."""
