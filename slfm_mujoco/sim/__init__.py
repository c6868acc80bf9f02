"""Runs: scenarios, the plant registry, the one closed loop, metrics, the trace, comparisons."""
