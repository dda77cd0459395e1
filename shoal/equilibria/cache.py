"""On-disk cache of compatible Hessians (5.130): the SLSQP solve takes seconds per obstacle, and a
fleet run builds every clf_adaptive controller twice (scenario validation in `shoal run`, then
the agent process). Entries are keyed by a digest of every number the solve depends on.

Directory: $SHOAL_CACHE_DIR, else $XDG_CACHE_HOME/shoal, else ~/.cache/shoal; file
compatible_hessians/<sha256>.json. A missing, unreadable or corrupt entry is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from shoal.equilibria.compatibility import SAFE_TOL, compatible_hessian
from shoal.equilibria.problem import QuadraticProblem


def cache_dir() -> Path:
    root = os.environ.get("SHOAL_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "shoal"


def problem_key(problem: QuadraticProblem, i: int, eps: float) -> str:
    parts = [problem.kind, problem.A, problem.B, problem.clf_hessian, problem.clf_center,
             problem.cbf_hessians[i], problem.cbf_centers[i], problem.p, problem.alpha,
             problem.beta(i), eps]
    text = json.dumps([np.asarray(x, float).tolist() if not isinstance(x, str) else x
                       for x in parts])
    return hashlib.sha256(text.encode()).hexdigest()


def cached_compatible_hessian(problem: QuadraticProblem, i: int, eps: float = SAFE_TOL
                              ) -> np.ndarray:
    """`compatible_hessian(problem, i, eps).H`, read from the cache when present."""
    path = cache_dir() / "compatible_hessians" / f"{problem_key(problem, i, eps)}.json"
    n = problem.n
    try:
        H = np.asarray(json.loads(path.read_text())["H"], float)
        if H.shape == (n, n) and np.all(np.isfinite(H)):
            return H
    except (OSError, ValueError, KeyError, TypeError):
        pass
    H = compatible_hessian(problem, i, eps).H
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"H": H.tolist()}))
        tmp.replace(path)  # atomic: concurrent readers see the whole entry or none
    except OSError:
        pass  # a read-only cache only costs time
    return H
