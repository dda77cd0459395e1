"""Read a PROBLEM.toml (docs/equilibria.md) into a QuadraticProblem. I/O only; every bad
value raises ScenarioError naming the table and key."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shoal import shipped
from shoal.checks import number
from shoal.equilibria.problem import QuadraticProblem
from shoal.errors import ScenarioError

TABLES = {
    "system": {"kind", "A", "B", "g"},
    "clf": {"hessian", "center"},
    "cbf": {"hessian", "center"},
    "qp": {"p", "alpha", "beta"},
    "adaptive": {"kappa", "safe_tol"},
    "rotating": {"p1", "p2", "eps", "sigma", "omega_eps"},
    "simulate": {"duration", "dt"},
}
TOP = {"name", "description"}


@dataclass(frozen=True)
class ProblemFile:
    problem: QuadraticProblem
    adaptive: dict[str, float]
    rotating: dict[str, Any]
    simulate: dict[str, float]


def _matrix(value: Any, key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(key, "expected a list of numbers (rows of a matrix)") from None
    if arr.ndim != (len(shape) if shape else arr.ndim) or (shape and any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=True))):
        want = "x".join("n" if s is None else str(s) for s in shape) if shape else "?"
        raise ScenarioError(key, f"expected shape {want}, got {'x'.join(map(str, arr.shape))}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(key, "values must be finite")
    return arr


def _hessian(value: Any, key: str, n: int) -> np.ndarray:
    H = _matrix(value, key, (n, n))
    if not np.allclose(H, H.T, atol=1e-12 * (1 + np.abs(H).max())):
        raise ScenarioError(key, "must be symmetric")
    if np.min(np.linalg.eigvalsh(H)) <= 0:
        raise ScenarioError(key, "must be positive definite")
    return H


def _number(table: dict, name: str, key: str, default: float, positive: bool = True) -> float:
    return number(f"{key}.{name}", table.get(name, default), positive=positive)


def _table(data: dict, name: str, required: bool = True) -> dict:
    t = data.get(name)
    if t is None:
        if required:
            raise ScenarioError(name, "missing table")
        return {}
    if not isinstance(t, dict):
        raise ScenarioError(name, "expected a table")
    unknown = set(t) - TABLES[name]
    if unknown:
        raise ScenarioError(f"{name}.{sorted(unknown)[0]}",
                            f"unknown key (expected one of {', '.join(sorted(TABLES[name]))})")
    return t


def parse_problem(data: dict[str, Any]) -> ProblemFile:
    unknown = set(data) - set(TABLES) - TOP
    if unknown:
        raise ScenarioError(sorted(unknown)[0], "unknown table")
    clf = _table(data, "clf")
    if "center" not in clf:
        raise ScenarioError("clf.center", "missing")
    x0 = _matrix(clf["center"], "clf.center", (None,))
    n = x0.size
    if n < 2:
        raise ScenarioError("clf.center", "the state needs at least 2 components")
    if "hessian" not in clf:
        raise ScenarioError("clf.hessian", "missing")
    H_V = _hessian(clf["hessian"], "clf.hessian", n)
    system = _table(data, "system")
    kind = system.get("kind")
    if kind not in ("lti", "driftless"):
        raise ScenarioError("system.kind", f"expected 'lti' or 'driftless', got {kind!r}")
    if kind == "lti":
        for k in ("A", "B"):
            if k not in system:
                raise ScenarioError(f"system.{k}", "missing (required for kind = 'lti')")
        A = _matrix(system["A"], "system.A", (n, n))
        B = _matrix(system["B"], "system.B", (n, None))
        if "g" in system:
            raise ScenarioError("system.g", "only for kind = 'driftless' (use B)")
    else:
        if "A" in system or "B" in system:
            raise ScenarioError("system.A" if "A" in system else "system.B",
                                "not used by kind = 'driftless' (give g)")
        A = np.zeros((n, n))
        B = _matrix(system.get("g", np.eye(n).tolist()), "system.g", (n, n))
        if np.linalg.matrix_rank(B) < n:
            raise ScenarioError("system.g", "must have full rank (Assumption 11, (5.118))")
    cbf_list = data.get("cbf", [])
    if not isinstance(cbf_list, list) or not cbf_list:
        raise ScenarioError("cbf", "give at least one [[cbf]] table")
    hs, cs = [], []
    for i, t in enumerate(cbf_list):
        key = f"cbf[{i}]"
        if not isinstance(t, dict):
            raise ScenarioError(key, "expected a table")
        unknown = set(t) - TABLES["cbf"]
        if unknown:
            raise ScenarioError(f"{key}.{sorted(unknown)[0]}", "unknown key")
        for k in ("hessian", "center"):
            if k not in t:
                raise ScenarioError(f"{key}.{k}", "missing")
        H = _hessian(t["hessian"], f"{key}.hessian", n)
        c = _matrix(t["center"], f"{key}.center", (n,))
        d = x0 - c
        if 0.5 * d @ H @ d - 0.5 <= 0:
            raise ScenarioError("clf.center", f"lies inside the unsafe set of cbf[{i}] "
                                "(h_i(x0) <= 0, Assumption 8 / Lemma 5.3.1 (i))")
        hs.append(H)
        cs.append(c)
    qp = _table(data, "qp", required=False)
    p = _number(qp, "p", "qp", 1.0)
    alpha = _number(qp, "alpha", "qp", 1.0)
    beta = qp.get("beta", 1.0)
    if isinstance(beta, list):
        if len(beta) != len(hs):
            raise ScenarioError("qp.beta", f"expected {len(hs)} values (one per [[cbf]])")
        betas = tuple(_number({"beta": b}, "beta", "qp", 1.0) for b in beta)
    else:
        betas = (_number(qp, "beta", "qp", 1.0),) * len(hs)
    problem = QuadraticProblem(kind, A, B, H_V, x0, tuple(hs), tuple(cs), p, alpha, betas)
    ad = _table(data, "adaptive", required=False)
    adaptive = {"kappa": _number(ad, "kappa", "adaptive", 5.0),
                "safe_tol": _number(ad, "safe_tol", "adaptive", 1.8)}
    if adaptive["safe_tol"] <= 1:
        raise ScenarioError("adaptive.safe_tol", "must be > 1 (epsilon of Lemma 5.3.2)")
    ro = _table(data, "rotating", required=False)
    sigma = ro.get("sigma", "exp")
    if sigma not in ("exp", "rational"):
        raise ScenarioError("rotating.sigma", "expected 'exp' (exp(-h^2)) or 'rational' "
                            "(1/(1+h^2))")
    rotating = {"p1": _number(ro, "p1", "rotating", 5.0), "p2": _number(ro, "p2", "rotating", 5.0),
                "eps": _number(ro, "eps", "rotating", 0.1), "sigma": sigma,
                "omega_eps": _number(ro, "omega_eps", "rotating", 0.5)}
    si = _table(data, "simulate", required=False)
    simulate = {"duration": _number(si, "duration", "simulate", 30.0),
                "dt": _number(si, "dt", "simulate", 0.01)}
    return ProblemFile(problem, adaptive, rotating, simulate)


def load_problem(path: str | Path) -> ProblemFile:
    """Read PROBLEM.toml; a bare name that is not a file, such as `integrator`, reads the
    shipped problem (shoal/shipped.py)."""
    arg, path = path, shipped.find(path, shipped.PROBLEMS)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError("file", "not found" + shipped.not_found_hint(
            arg, shipped.PROBLEMS, "problem"), str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("toml", str(exc), str(path)) from None
    try:
        return parse_problem(data)
    except ScenarioError as exc:
        raise exc.in_file(str(path)) from None
