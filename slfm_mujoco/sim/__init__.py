"""Runs: the plant registry, the one closed loop and its compiled engine, open loop, validation.

Also what a run leaves: metrics, the trace, run directories, provenance, comparisons.
"""
