"""The quadratic problem of sec. 5.3 ((5.115)-(5.118)) and its generalised-QP form (5.1)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from shoal.equilibria.functions import Linear, TransformedCLF, barrier
from shoal.equilibria.generalised_qp import GeneralisedQP, driftless_system, lti_system
from shoal.equilibria.pencil import Pencil, driftless_pencil, lti_pencil


@dataclass(frozen=True)
class QuadraticProblem:
    """kind 'lti': x_dot = A (x - x0) + B u; kind 'driftless': x_dot = B u (B = g, full rank).
    CLF: transformed quadratic calV = 0.5 dx' H_V dx (5.115); CBFs (5.116)."""

    kind: str
    A: np.ndarray
    B: np.ndarray
    clf_hessian: np.ndarray
    clf_center: np.ndarray
    cbf_hessians: tuple[np.ndarray, ...]
    cbf_centers: tuple[np.ndarray, ...]
    p: float = 1.0
    alpha: float = 1.0
    betas: tuple[float, ...] = ()

    @property
    def n(self) -> int:
        return self.clf_center.size

    def beta(self, i: int) -> float:
        return self.betas[i] if self.betas else 1.0

    def with_clf_hessian(self, H: np.ndarray) -> QuadraticProblem:
        return replace(self, clf_hessian=np.asarray(H, float))

    def only_cbf(self, i: int) -> QuadraticProblem:
        return replace(self, cbf_hessians=(self.cbf_hessians[i],),
                       cbf_centers=(self.cbf_centers[i],), betas=(self.beta(i),))

    def pencil(self, i: int) -> Pencil:
        H_h, x_i = self.cbf_hessians[i], self.cbf_centers[i]
        if self.kind == "lti":
            return lti_pencil(self.A, self.B, self.clf_hessian, self.clf_center, H_h, x_i, self.p)
        return driftless_pencil(self.clf_hessian, self.clf_center, H_h, x_i, self.p)

    def generalised_qp(self, clf_hessian: np.ndarray | None = None) -> GeneralisedQP:
        """The CLF-CBF QP (2.41) with V = sqrt(2 calV / alpha) (sec. 5.3.5)."""
        H = self.clf_hessian if clf_hessian is None else clf_hessian
        system = (lti_system(self.A, self.B, self.clf_center) if self.kind == "lti"
                  else driftless_system(self.B))
        cbfs = tuple(barrier(H_h, c) for H_h, c in zip(self.cbf_hessians, self.cbf_centers,
                                                           strict=True))
        return GeneralisedQP(system, TransformedCLF(H, self.clf_center, self.alpha), cbfs,
                             p=self.p, alpha=Linear(self.alpha),
                             betas=tuple(Linear(self.beta(i)) for i in range(len(cbfs))))

    def barrier_values(self, x: np.ndarray) -> np.ndarray:
        """h_i(x) for every CBF; x may be (n,) or (k, n)."""
        x = np.atleast_2d(x)
        out = []
        for H_h, c in zip(self.cbf_hessians, self.cbf_centers, strict=True):
            d = x - c
            out.append(0.5 * np.einsum("ki,ij,kj->k", d, H_h, d) - 0.5)
        return np.array(out).T

    def clf_condition_holds(self) -> bool:
        """Assumption 10 for LTI: H_V A + A' H_V negative definite (sec. 5.3.1; A Hurwitz is
        only necessary). Driftless systems have L_f V = 0: the condition is void."""
        if self.kind != "lti":
            return True
        S = self.clf_hessian @ self.A + self.A.T @ self.clf_hessian
        return bool(np.max(np.linalg.eigvalsh(S)) < 0)
