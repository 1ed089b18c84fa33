"""Benchmarks and committed result runs of sdfdem (``python -m benchmarks ...``)."""
