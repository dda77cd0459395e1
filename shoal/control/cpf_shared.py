"""Shared pair rows of CPF decided without serialisation (docs/cpf.md "Shared pair rows") [ours].

Pure math: numpy in, numpy out. In a lockstep tick k every vehicle decides at the same time on
its neighbours' PathInfo of tick k-1, so it knows a neighbour's previous rate and command
exactly but not the ones it is choosing now. For a pair (i, j) of virtual points (outer QP,
velocities grad_i theta_i) or of positions (inner QP, velocities u_i), with p = (own point -
neighbour's point), h = |p| - D_s, n = p / |p|, split the rate of h at the tick,
h_dot = c_i + c_j, into the contributions c_i = n^T v_i and c_j = -n^T v_j. Both vehicles
compute the pair's surplus over h_dot >= -beta h with both previous velocities held,

    S = c_i(k-1) + c_j(k-1) + beta h,       c(k-1): the previous velocities on today's n,

and each keeps its own contribution above its previous one less half of S:

    c_i >= c_i(k-1) - S / 2 = (c_i(k-1) - c_j(k-1) - beta h) / 2          (4.30s)/(4.27s)

(j's row is the same with i and j swapped). The two rows add up to h_dot >= -beta h whatever
either vehicle picks within its own row, so on straight paths (integrators: straight segments
over a tick) the convexity of the norm, |p + dt w| >= |p| + dt n^T w, gives
h(k+1) >= (1 - beta dt) h(k) >= 0 for beta dt < 1: D_s is kept with estimates one tick old.
Holding the previous velocity satisfies the row whenever S >= 0, so the rows only bind (and
can only conflict) in a pair that has used up its surplus.

The rows filter a nominal value (the thesis QP's theta_i or u_i): the closest value that keeps
every pair row, min |v - v_nom|^2. If no value keeps them all, the least-violating one (a
slack per row weighted FALLBACK_WEIGHT) is returned with `fallback` = True.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from shoal.control.cpf import FALLBACK_WEIGHT, CpfSolution, NeighbourEstimate, _unit
from shoal.control.qp import solve_qp


def pair_bound(c_own: float, c_other: float, beta_h: float) -> float:
    """(4.30s)/(4.27s): the least contribution c_i = (c_i(k-1) - c_j(k-1) - beta h) / 2."""
    return 0.5 * (c_own - c_other - beta_h)


def shared_rate(theta_nom: float, x_d: np.ndarray, grad: np.ndarray,
                pairs: Sequence[NeighbourEstimate], beta: float, safety_distance: float,
                theta_prev: float) -> CpfSolution:
    """The rate closest to `theta_nom` that keeps (4.30s) toward every neighbour of `pairs`
    (virtual points x_dj, tangents grad_j, previous rates theta_j)."""
    rows, lo, ids = [], [], []
    for n in pairs:
        nrm, d = _unit(x_d - n.x_d, grad - n.grad)
        a = float(nrm @ grad)
        rows.append([a])
        lo.append(pair_bound(a * theta_prev, -float(nrm @ n.grad) * n.theta,
                             beta * (d - safety_distance)))
        ids.append(n.id)
    sol = _filter(np.array([float(theta_nom)]), rows, lo, ids)
    sol.value = np.array(float(sol.value[0]))
    return sol


def shared_command(u_nom: np.ndarray, x: np.ndarray, pairs: Sequence[NeighbourEstimate],
                   beta: float, safety_distance: float, u_prev: np.ndarray,
                   u_max: float = float("inf")) -> CpfSolution:
    """The command closest to `u_nom` (per axis within u_max) that keeps (4.27s) toward every
    neighbour of `pairs` (positions x_j, previous commands u_j)."""
    rows, lo, ids = [], [], []
    u_prev = np.asarray(u_prev, float)[:2]
    for n in pairs:
        nrm, d = _unit(x - n.x, x - n.x_d)
        rows.append([float(nrm[0]), float(nrm[1])])
        lo.append(pair_bound(float(nrm @ u_prev), -float(nrm @ n.u),
                             beta * (d - safety_distance)))
        ids.append(n.id)
    return _filter(np.asarray(u_nom, float)[:2], rows, lo, ids, u_max)


def _filter(v_nom: np.ndarray, rows: list, lo: list, ids: list,
            bound: float = float("inf")) -> CpfSolution:
    k = v_nom.size
    x_l, x_u = np.full(k, -bound), np.full(k, bound)
    if not rows:
        return CpfSolution(np.clip(v_nom, x_l, x_u), 0.0, "solved", 0.0)
    G, h_l = np.array(rows, float), np.array(lo, float)
    P, c = 2.0 * np.eye(k), -2.0 * v_nom
    res = solve_qp(P, c, G, h_u=np.full(len(rows), np.inf), h_l=h_l, x_l=x_l, x_u=x_u)
    fallback = res.x is None
    status, us = res.status, res.solve_us
    if fallback:
        m = len(rows)
        P2 = np.zeros((k + m, k + m))
        P2[:k, :k] = P
        P2[k:, k:] = 2.0 * FALLBACK_WEIGHT * np.eye(m)
        G2 = np.hstack([G, np.eye(m)])  # row + s_j >= bound
        res = solve_qp(P2, np.concatenate([c, np.zeros(m)]), G2, h_u=np.full(m, np.inf),
                       h_l=h_l, x_l=np.concatenate([x_l, np.zeros(m)]),
                       x_u=np.concatenate([x_u, np.full(m, np.inf)]))
        us += res.solve_us
        if res.x is None:  # keep the nominal value within the bound
            return CpfSolution(np.clip(v_nom, x_l, x_u), 0.0, status, us, fallback=True)
    v = np.asarray(res.x[:k], float)
    barrier = {j: float(G[r] @ v - h_l[r]) for r, j in enumerate(ids)}
    return CpfSolution(v, 0.0, status, us, [j for j, b in barrier.items() if b <= 1e-9],
                       barrier, fallback)
