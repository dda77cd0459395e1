"""Analysis and simulation results as JSON-ready dicts and text tables (no I/O)."""

from __future__ import annotations

from typing import Any

import numpy as np

from shoal.equilibria.analysis import Analysis, CBFAnalysis


def _num(x: float) -> float | str:
    if x == np.inf:
        return "inf"
    if x == -np.inf:
        return "-inf"
    return float(x)


def cbf_dict(c: CBFAnalysis) -> dict[str, Any]:
    return {
        "index": c.index,
        "boundary_equilibria": [
            {"lambda": float(p.lam), "x": [float(v) for v in p.x], "stable": p.stable,
             "stable_thesis": p.stable_thesis, "stable_exact": p.stable_exact}
            for p in c.points],
        "nsd_intervals": [[_num(a), _num(b)] for a, b in c.q.nsd],
        "q0": float(c.q.q0),
        "compatible": c.compatible,
        "dropped_roots": [{"lambda": float(d.lam), "reason": d.reason} for d in c.q.dropped],
    }


def analysis_dict(a: Analysis, compat: list[tuple[np.ndarray, CBFAnalysis]] | None = None
                  ) -> dict[str, Any]:
    out: dict[str, Any] = {
        "cbfs": [cbf_dict(c) for c in a.cbfs],
        "interior_equilibria": [{"x": [float(v) for v in p.x], "stable": p.stable_thesis,
                                 "stable_thesis": p.stable_thesis,
                                 "stable_exact": p.stable_exact} for p in a.interior],
        "warnings": list(a.warnings),
    }
    if compat is not None:
        for d, (H, c) in zip(out["cbfs"], compat, strict=True):
            d["compatible_hessian"] = [[float(v) for v in row] for row in H]
            d["compatible_analysis"] = cbf_dict(c)
    return out


def _fmt_end(v: float | str) -> str:
    return v if isinstance(v, str) else f"{v:.4f}"


def _fmt_x(x: list[float]) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in x) + ")"


def _fmt_compatible(c: dict[str, Any]) -> str:
    if c["compatible"] is not None:
        return str(c["compatible"])
    n = len(c["dropped_roots"])
    return f"unknown ({n} candidate root(s) dropped)" if n else "unknown"


def analysis_text(d: dict[str, Any]) -> str:
    lines = []
    for c in d["cbfs"]:
        lines.append(f"cbf {c['index']}: q(0) = {c['q0']:.4f}, "
                     f"compatible = {_fmt_compatible(c)}")
        lines.append("  NSD intervals of S: " + ", ".join(
            f"({_fmt_end(a)}, {_fmt_end(b)})" for a, b in c["nsd_intervals"]))
        lines.append(f"  {'lambda':>12}  {'x':<34} {'stable':>6} {'thesis':>6} {'exact':>6}")
        for e in c["boundary_equilibria"]:
            lines.append(f"  {e['lambda']:12.4f}  {_fmt_x(e['x']):<34} {e['stable']!s:>6} "
                         f"{e['stable_thesis']!s:>6} {e['stable_exact']!s:>6}")
        if "compatible_hessian" in c:
            H = c["compatible_hessian"]
            lines.append("  compatible Hessian (5.130): " + "; ".join(
                " ".join(f"{v:.4f}" for v in row) for row in H))
            ca = c["compatible_analysis"]
            lines.append(f"    its analysis: compatible = {_fmt_compatible(ca)}, equilibria: " +
                         ", ".join(f"lambda {e['lambda']:.4f} {_fmt_x(e['x'])} "
                                   f"{'stable' if e['stable'] else 'unstable'}"
                                   for e in ca["boundary_equilibria"]))
    for e in d["interior_equilibria"]:
        lines.append(f"interior equilibrium {_fmt_x(e['x'])}: stable = {e['stable']} "
                     f"(thesis {e['stable_thesis']}, exact {e['stable_exact']})")
    for w in d["warnings"]:
        lines.append(f"warning: {w}")
    return "\n".join(lines)
