"""The one check of a number read from a user's file (scenario, problem file, `--set`,
`--fault`): a finite int or float (not a bool), optionally within bounds, else a ScenarioError
naming the key."""

from __future__ import annotations

import math
from typing import Any

from shoal.errors import ScenarioError


def number(key: str, v: Any, lo: float | None = None, hi: float | None = None,
           positive: bool = False) -> float:
    """`v` as a float; lo/hi are inclusive bounds, `positive` asks for v > 0."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(key, f"expected a number, got {v!r}")
    if positive and not v > 0:
        raise ScenarioError(key, f"must be > 0, got {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        if hi is None:
            raise ScenarioError(key, f"must be >= {lo:g}, got {v!r}")
        if lo is None:
            raise ScenarioError(key, f"must be <= {hi:g}, got {v!r}")
        raise ScenarioError(key, f"must be in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)
