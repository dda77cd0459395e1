"""The one validating wrapper around piqp's dense solver that every Shoal QP goes through.

piqp form: min 1/2 x'Px + c'x  s.t.  h_l <= Gx <= h_u,  x_l <= x <= x_u.
piqp traps (measured with piqp 0.7): arguments by keyword only; shapes checked here
(piqp does not raise on a wrong shape); `solve` only after a successful `setup`; the status is
always checked (an infeasible problem returns a finite, meaningless x); NaN input (also a NaN
bound) is rejected here instead of reaching the solver.

Workspaces: one piqp solver is kept per problem shape (variables, rows, tolerances) and thread
and set up again for each problem instead of a new solver per call (a quarter cheaper, and the
same numbers as a new solver: piqp's `update` takes another numerical path, which moved a
degenerate CLF-CBF solution by 1e-8); a solver whose setup raised is dropped. `reset_workspaces`
forgets them all.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import piqp


@dataclass
class QPResult:
    x: np.ndarray | None  # None unless status == "solved"
    status: str  # "solved", "infeasible", "max_iter", "invalid_input", "error"
    solve_us: float
    iterations: int = 0


_STATUS = {
    piqp.PIQP_SOLVED: "solved",
    piqp.PIQP_PRIMAL_INFEASIBLE: "infeasible",
    piqp.PIQP_DUAL_INFEASIBLE: "infeasible",
    piqp.PIQP_MAX_ITER_REACHED: "max_iter",
}


_sum, _max, _isnan = np.add.reduce, np.maximum.reduce, math.isnan
_WORKSPACES: dict[tuple, piqp.DenseSolver] = {}
_MAX_WORKSPACES = 64


def reset_workspaces() -> None:
    """Forget every kept solver (the next call of each shape sets a new one up)."""
    _WORKSPACES.clear()


def solve_qp(P: np.ndarray, c: np.ndarray, G: np.ndarray | None = None,
             h_u: np.ndarray | None = None, h_l: np.ndarray | None = None,
             x_l: np.ndarray | None = None, x_u: np.ndarray | None = None,
             eps_abs: float = 1e-9, eps_rel: float = 1e-9) -> QPResult:
    """Solve one dense QP. Never raises on numerical trouble; read `status`.

    Rejected as "invalid_input" before piqp sees them: a wrong shape, a non-finite entry of P,
    c or G, a NaN bound (infinite bounds are allowed)."""
    t0 = time.perf_counter()
    P = np.asarray(P, float)
    c = np.asarray(c, float)
    if P.ndim != 2:
        P = np.atleast_2d(P)
    if c.ndim != 1:
        c = c.ravel()
    n = c.size
    if P.shape != (n, n):
        return QPResult(None, "invalid_input", 0.0)
    kw: dict[str, np.ndarray] = {"P": P, "c": c}
    data = [P.ravel(), c]  # must be finite
    bounds = []  # may be +-inf, never NaN
    if G is not None:
        G = np.asarray(G, float)
        if G.ndim != 2:
            G = np.atleast_2d(G)
        m = G.shape[0]
        if G.shape != (m, n):
            return QPResult(None, "invalid_input", 0.0)
        hu = np.full(m, np.inf) if h_u is None else np.asarray(h_u, float).ravel()
        hl = np.full(m, -np.inf) if h_l is None else np.asarray(h_l, float).ravel()
        if hu.shape != (m,) or hl.shape != (m,):
            return QPResult(None, "invalid_input", 0.0)
        data.append(G.ravel())
        bounds += [hu, hl]
        kw["G"], kw["h_u"], kw["h_l"] = G, hu, hl
    if x_l is not None:
        x_l = np.asarray(x_l, float).ravel()
        if x_l.shape != (n,):
            return QPResult(None, "invalid_input", 0.0)
        bounds.append(x_l)
        kw["x_l"] = x_l
    if x_u is not None:
        x_u = np.asarray(x_u, float).ravel()
        if x_u.shape != (n,):
            return QPResult(None, "invalid_input", 0.0)
        bounds.append(x_u)
        kw["x_u"] = x_u
    # one check per kind on the concatenation: per-array checks cost more than the solve;
    # x * 0 is 0 for a finite x and NaN for +-inf or NaN, so one sum finds a non-finite datum,
    # and a maximum is NaN iff a bound is
    if _isnan(_sum(np.concatenate(data) * 0.0)) or (
            bounds and _isnan(_max(np.concatenate(bounds), initial=-math.inf))):
        return QPResult(None, "invalid_input", 0.0)
    key = (threading.get_ident(), n, -1 if G is None else G.shape[0], eps_abs, eps_rel)
    solver = _WORKSPACES.pop(key, None)
    if solver is None:
        solver = piqp.DenseSolver()
        settings = solver.settings
        settings.eps_abs = eps_abs
        settings.eps_rel = eps_rel
        settings.verbose = False
    try:
        solver.setup(**kw)
    except Exception:  # piqp raises ValueError/RuntimeError on rejected data
        return QPResult(None, "error", (time.perf_counter() - t0) * 1e6)
    if len(_WORKSPACES) >= _MAX_WORKSPACES:
        _WORKSPACES.pop(next(iter(_WORKSPACES)))
    _WORKSPACES[key] = solver  # only a solver set up without error is solved and kept
    status = solver.solve()
    dt = (time.perf_counter() - t0) * 1e6
    name = _STATUS.get(status, "error")
    result = solver.result
    x = np.array(result.x, float)
    if name == "solved" and _isnan(_sum(x * 0.0)):  # a non-finite entry
        name = "error"
    iters = int(getattr(result.info, "iter", 0))
    return QPResult(x if name == "solved" else None, name, dt, iters)
