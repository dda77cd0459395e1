"""Offline analysis of recorded runs: pure functions of time-series arrays."""
