"""Scalar fields (CLF V, CBFs h_i) and class-K gains used by the generalised QP (5.1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class ScalarField(Protocol):
    """A C^2 function R^n -> R with gradient and Hessian."""

    def value(self, x: np.ndarray) -> float: ...

    def grad(self, x: np.ndarray) -> np.ndarray: ...

    def hess(self, x: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Linear:
    """Class-K (or extended class-K_inf) gain alpha(s) = gain * s."""

    gain: float

    def value(self, s: float) -> float:
        return self.gain * s

    def deriv(self, s: float) -> float:
        return self.gain


@dataclass(frozen=True)
class Quadratic:
    """0.5 (x - center)' H (x - center) - offset.

    offset = 0: a quadratic CLF used directly (secs. 5.1-5.2);
    offset = 0.5: the CBF h_i of (5.116), unsafe set inside the ellipsoid."""

    hessian: np.ndarray
    center: np.ndarray
    offset: float = 0.0

    def value(self, x: np.ndarray) -> float:
        d = x - self.center
        return float(0.5 * d @ self.hessian @ d - self.offset)

    def grad(self, x: np.ndarray) -> np.ndarray:
        return self.hessian @ (x - self.center)

    def hess(self, x: np.ndarray) -> np.ndarray:
        return self.hessian


def barrier(hessian: np.ndarray, center: np.ndarray) -> Quadratic:
    """(5.116) h_i = 0.5 dx_i' H_hi dx_i - 0.5."""
    return Quadratic(np.asarray(hessian, float), np.asarray(center, float), 0.5)


@dataclass(frozen=True)
class TransformedCLF:
    """The CLF V = sqrt(2 calV / alpha) whose transform (Def. 5.1.6, (5.102)) is the quadratic
    calV = 0.5 dx' H dx of (5.115), for linear alpha(V) = alpha V. Then alpha(V) grad V =
    grad calV = H dx (5.100): the equilibrium equations are polynomial in x."""

    hessian: np.ndarray
    center: np.ndarray
    alpha: float

    def transformed(self, x: np.ndarray) -> float:
        d = x - self.center
        return float(0.5 * d @ self.hessian @ d)

    def value(self, x: np.ndarray) -> float:
        return float(np.sqrt(2.0 * self.transformed(x) / self.alpha))

    def grad(self, x: np.ndarray) -> np.ndarray:
        # (5.100) grad V = grad calV / alpha(V); undefined at the centre
        return self.hessian @ (x - self.center) / (self.alpha * self.value(x))

    def hess(self, x: np.ndarray) -> np.ndarray:
        v = self.value(x)
        gv = self.grad(x)
        return self.hessian / (self.alpha * v) - np.outer(gv, gv) / v
