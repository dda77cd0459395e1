"""Full analysis of a quadratic problem: per CBF the boundary equilibria from q(lambda) = 1
with both stability verdicts, NSD intervals, q(0) and compatibility; interior equilibria."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space

from shoal.equilibria.pencil import QAnalysis, analyse_pencil
from shoal.equilibria.problem import QuadraticProblem
from shoal.equilibria.stability import boundary_verdict, interior_verdict


@dataclass(frozen=True)
class BoundaryPoint:
    lam: float
    x: np.ndarray
    stable_thesis: bool  # S(lambda_e) NSD (Lemma 5.3.1 (iv), Thm 5.1.6)
    stable_exact: bool  # eigenvalues of the QP closed-loop Jacobian
    eigenvalues: np.ndarray
    inside_other: list[int]  # other CBFs violated at x (then not an equilibrium of the full QP)

    @property
    def stable(self) -> bool:
        return self.stable_thesis


@dataclass(frozen=True)
class CBFAnalysis:
    index: int
    q: QAnalysis
    points: list[BoundaryPoint]

    @property
    def compatible(self) -> bool | None:
        """Cor. 5.3.1.1 verdict; None (unknown) when a candidate root was dropped."""
        return self.q.compatible


@dataclass(frozen=True)
class InteriorPoint:
    x: np.ndarray
    stable_thesis: bool
    stable_exact: bool


@dataclass(frozen=True)
class Analysis:
    cbfs: list[CBFAnalysis]
    interior: list[InteriorPoint]
    warnings: list[str] = field(default_factory=list)


def analyse_cbf(problem: QuadraticProblem, i: int, clf_hessian: np.ndarray | None = None
                ) -> CBFAnalysis:
    prob = problem if clf_hessian is None else problem.with_clf_hessian(clf_hessian)
    q = analyse_pencil(prob.pencil(i))
    single = prob.only_cbf(i).generalised_qp()
    points = []
    for e in q.equilibria:
        # the pencil's lambda multiplies grad h = H_h nu in (5.117)/(5.118): it is the KKT
        # multiplier of the CBF row
        verdict = boundary_verdict(single, e.x, [0], np.array([e.lam]))
        others = [j for j, v in enumerate(prob.barrier_values(e.x)[0]) if j != i and v < 0]
        points.append(BoundaryPoint(e.lam, e.x, e.stable, verdict.stable_exact,
                                    verdict.eigenvalues, others))
    return CBFAnalysis(i, q, points)


def interior_equilibria(problem: QuadraticProblem) -> tuple[list[InteriorPoint], list[str]]:
    """(5.8) f_nom = p alpha(V) G grad V, i.e. N (x - x0) = 0 in the quadratic case."""
    warnings = []
    qp = problem.generalised_qp()
    N = problem.pencil(0).N if problem.cbf_hessians else (
        problem.p * problem.B @ problem.B.T @ problem.clf_hessian - problem.A)
    K = null_space(N, rcond=1e-10)
    if K.shape[1]:
        warnings.append(f"N = p B B' H_V - A is singular: a {K.shape[1]}-dimensional set of "
                        "interior equilibria passes through the CLF centre")
    v = interior_verdict(qp, problem.clf_center)
    return [InteriorPoint(problem.clf_center, v.stable_thesis, v.stable_exact)], warnings


def analyse(problem: QuadraticProblem) -> Analysis:
    warnings = []
    if not problem.clf_condition_holds():
        warnings.append("the CLF violates the CLF condition (Assumption 10): H_V A + A' H_V is "
                        "not negative definite; results are still computed")
    cbfs = [analyse_cbf(problem, i) for i in range(len(problem.cbf_hessians))]
    for c in cbfs:
        for pt in c.points:
            if pt.stable_thesis != pt.stable_exact:
                warnings.append(f"cbf {c.index}: at lambda = {pt.lam:.6g} the thesis test "
                                "(S(lambda) NSD) and the exact Jacobian disagree")
            if pt.inside_other:
                warnings.append(f"cbf {c.index}: the equilibrium at lambda = {pt.lam:.6g} lies "
                                f"inside the unsafe set of cbf {pt.inside_other}")
        if c.q.continua:
            warnings.append(f"cbf {c.index}: a continuum of boundary equilibria at lambda = "
                            f"{c.q.continua}; their stability is not classified")
        if c.q.dropped:
            warnings.append(f"cbf {c.index}: {len(c.q.dropped)} candidate root(s) of z(lambda) "
                            "dropped: " + "; ".join(f"lambda = {d.lam:.6g} ({d.reason})"
                                                    for d in c.q.dropped))
        if c.compatible is None:
            warnings.append(f"cbf {c.index}: compatibility unknown (Cor. 5.3.1.1 needs every "
                            "boundary equilibrium classified)")
    interior, w = interior_equilibria(problem)
    for pt in interior:
        if pt.stable_thesis != pt.stable_exact:
            warnings.append("the interior equilibrium's thesis test (Thm 5.1.4) and the exact "
                            "test disagree")
    return Analysis(cbfs, interior, warnings + w)
