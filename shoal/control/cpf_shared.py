"""Pair rows of CPF decided without serialisation (docs/cpf.md "Half pair rows", "Shared pair
rows") [ours]. Pure math: numpy in, numpy out.

Half rows (4.30h)/(4.27h), the default: each vehicle keeps its half of the pair's decay,
c_i >= -beta h / 2, on the true n and h, for every neighbour point within the radius r of its
estimate (the age of the PathInfo sets r); the two halves add up whatever either picks, and
theta = 0, u = 0 keep every row (`half_rate`, `half_command`).

Shared rows (4.30s)/(4.27s): in a lockstep tick k every vehicle decides at the same time on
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

import math
from collections.abc import Sequence

import numpy as np

from shoal.control.cpf import FALLBACK_WEIGHT, CpfSolution, NeighbourEstimate, unit_xy
from shoal.control.qp import solve_qp


def pair_bound(c_own: float, c_other: float, beta_h: float) -> float:
    """(4.30s)/(4.27s): the least contribution c_i = (c_i(k-1) - c_j(k-1) - beta h) / 2."""
    return 0.5 * (c_own - c_other - beta_h)


def shared_rate(theta_nom: float, x_d: np.ndarray, grad: np.ndarray,
                pairs: Sequence[NeighbourEstimate], beta: float, safety_distance: float,
                theta_prev: float) -> CpfSolution:
    """The rate closest to `theta_nom` that keeps (4.30s) toward every neighbour of `pairs`
    (virtual points x_dj, tangents grad_j, previous rates theta_j)."""
    m = len(pairs)
    G, lo, ids = np.empty((m, 1)), np.empty(m), []
    xd0, xd1, g0, g1 = float(x_d[0]), float(x_d[1]), float(grad[0]), float(grad[1])
    for r, n in enumerate(pairs):
        jx, jy = n.x_d.tolist()
        jg0, jg1 = n.grad.tolist()
        n0, n1, d = unit_xy(xd0 - jx, xd1 - jy, g0 - jg0, g1 - jg1)
        a = n0 * g0 + n1 * g1
        G[r, 0] = a
        lo[r] = pair_bound(a * theta_prev, -(n0 * jg0 + n1 * jg1) * n.theta,
                           beta * (d - safety_distance))
        ids.append(n.id)
    sol = _filter(np.array([float(theta_nom)]), G, lo, ids)
    sol.value = np.array(float(sol.value[0]))
    return sol


def shared_command(u_nom: np.ndarray, x: np.ndarray, pairs: Sequence[NeighbourEstimate],
                   beta: float, safety_distance: float, u_prev: np.ndarray,
                   u_max: float = float("inf")) -> CpfSolution:
    """The command closest to `u_nom` (per axis within u_max) that keeps (4.27s) toward every
    neighbour of `pairs` (positions x_j, previous commands u_j)."""
    m = len(pairs)
    G, lo, ids = np.empty((m, 2)), np.empty(m), []
    x0, x1 = float(x[0]), float(x[1])
    p0, p1 = float(u_prev[0]), float(u_prev[1])
    for r, n in enumerate(pairs):
        jx, jy = n.x.tolist()
        dx, dy = n.x_d.tolist()
        n0, n1, d = unit_xy(x0 - jx, x1 - jy, x0 - dx, x1 - dy)
        G[r, 0], G[r, 1] = n0, n1
        u0, u1 = n.u.tolist()[:2]
        lo[r] = pair_bound(n0 * p0 + n1 * p1, -(n0 * u0 + n1 * u1),
                           beta * (d - safety_distance))
        ids.append(n.id)
    return _filter(np.asarray(u_nom, float)[:2], G, lo, ids, u_max)


def direction_error(radius: float, distance: float) -> float:
    """Largest |n - n_hat| for n = p / |p|, n_hat = p_hat / |p_hat|, |p - p_hat| <= radius,
    |p_hat| = distance: the angle between p and p_hat is at most asin(r / |p_hat|) (the
    tangent from the origin to the ball) and |n - n_hat| = 2 sin(angle / 2); any direction
    (2) when the ball holds the origin."""
    if radius <= 0:
        return 0.0
    if distance <= radius:
        return 2.0
    return 2.0 * math.sin(0.5 * math.asin(radius / distance))


def half_bound(beta: float, distance: float, radius: float, safety_distance: float) -> float:
    """(4.30h)/(4.27h) right-hand side: -beta max(0, |p_hat| - r - D_s) / 2, at most the true
    -beta h / 2 for every neighbour point within r of the estimate, given h >= 0."""
    return -0.5 * beta * max(0.0, distance - radius - safety_distance)


def half_rate(theta_nom: float, x_d: np.ndarray, grad: np.ndarray,
              pairs: Sequence[tuple[NeighbourEstimate, float]], beta: float,
              safety_distance: float, theta_max: float = float("inf")) -> CpfSolution:
    """The rate closest to `theta_nom` (|theta| <= theta_max) that keeps the half row (4.30h)
    toward every neighbour of `pairs`, (estimate, r): its virtual point lies within r of
    x_d of the estimate (docs/cpf.md "Half pair rows"). Rows, e = direction_error(r, |p_hat|):
        (n_hat . grad -+ e |grad|) theta >= -beta max(0, |p_hat| - r - D_s) / 2
    (both signs when r > 0: c_i = n . grad theta >= n_hat . grad theta - e |grad| |theta|).
    theta = 0 keeps every row."""
    g0, g1 = float(grad[0]), float(grad[1])
    g_norm = math.hypot(g0, g1)
    low, high = -theta_max, theta_max
    rows: list[tuple[int, float, float]] = []  # (id, coef, b): coef theta >= b, b <= 0
    for est, radius in pairs:
        jx, jy = est.x_d.tolist()
        jg0, jg1 = est.grad.tolist()
        n0, n1, d = unit_xy(float(x_d[0]) - jx, float(x_d[1]) - jy, g0 - jg0, g1 - jg1)
        a, e = n0 * g0 + n1 * g1, direction_error(radius, d) * g_norm
        b = half_bound(beta, d, radius, safety_distance)
        for coef in ((a,) if e == 0 else (a - e, a + e)):
            rows.append((est.id, coef, b))
            if coef > 0:
                low = max(low, b / coef)
            elif coef < 0:
                high = min(high, b / coef)
    # one variable: the rows make an interval that holds 0, and the minimiser of
    # (theta - theta_nom)^2 over it is the clipped nominal, exact, so no QP is needed
    theta = min(max(float(theta_nom), low), high)
    barrier: dict[int, float] = {}
    for j, coef, b in rows:
        barrier[j] = min(barrier.get(j, math.inf), coef * theta - b)
    return CpfSolution(np.array(theta), 0.0, "solved", 0.0,
                       [j for j, v in barrier.items() if v <= 1e-9], barrier)


# |u| <= max_k w_k . u / cos(pi / 8) over the 8 unit vectors w_k 45 degrees apart (the
# regular octagon circumscribing the unit circle), stored scaled by 1 / cos(pi / 8)
_OCTAGON = tuple((math.cos(k * math.pi / 4) / math.cos(math.pi / 8),
                  math.sin(k * math.pi / 4) / math.cos(math.pi / 8)) for k in range(8))


def half_command(u_nom: np.ndarray, x: np.ndarray,
                 pairs: Sequence[tuple[NeighbourEstimate, float]], beta: float,
                 safety_distance: float, u_max: float = float("inf")) -> CpfSolution:
    """The command closest to `u_nom` (per axis within u_max) that keeps the half row (4.27h)
    toward every neighbour of `pairs`, (estimate, r): its position lies within r of x of the
    estimate. Rows, e = direction_error(r, |p_hat|), for each of the 8 unit vectors w_k 45
    degrees apart when r > 0 (|u| <= max_k w_k . u / cos(pi / 8)):
        (n_hat - e w_k / cos(pi / 8)) . u >= -beta max(0, |p_hat| - r - D_s) / 2.
    u = 0 keeps every row."""
    x0, x1 = float(x[0]), float(x[1])
    rows, lo, ids = [], [], []
    for est, radius in pairs:
        jx, jy = est.x.tolist()
        dx, dy = est.x_d.tolist()
        n0, n1, d = unit_xy(x0 - jx, x1 - jy, x0 - dx, x1 - dy)
        e = direction_error(radius, d)
        b = half_bound(beta, d, radius, safety_distance)
        for w0, w1 in (((0.0, 0.0),) if e == 0 else _OCTAGON):
            rows.append([n0 - e * w0, n1 - e * w1])
            lo.append(b)
            ids.append(est.id)
    return _filter(np.asarray(u_nom, float)[:2], np.array(rows).reshape(-1, 2), np.array(lo),
                   ids, u_max, known_safe=True)


def _filter(v_nom: np.ndarray, G: np.ndarray, h_l: np.ndarray, ids: list,
            bound: float = float("inf"), known_safe: bool = False) -> CpfSolution:
    """min |v - v_nom|^2 s.t. G v >= h_l, |v_k| <= bound. When the nominal value clipped to
    the box keeps every row it is the exact minimiser (the box projection of a separable
    quadratic, feasible): returned without a QP, status "solved". `known_safe`: v = 0 keeps
    every row (the half rows), so a solver failure returns 0, reported as a fallback."""
    k = v_nom.size
    x_l, x_u = np.full(k, -bound), np.full(k, bound)
    v0 = np.minimum(np.maximum(v_nom, x_l), x_u)  # np.clip
    if not ids:
        return CpfSolution(v0, 0.0, "solved", 0.0)
    slack = (G @ v0 - h_l).tolist()
    if min(slack) >= 0:
        barrier = dict(zip(ids, slack, strict=True))
        return CpfSolution(v0, 0.0, "solved", 0.0,
                           [j for j, b in barrier.items() if b <= 1e-9], barrier)
    P, c = 2.0 * np.eye(k), -2.0 * v_nom
    m = len(ids)
    res = solve_qp(P, c, G, h_u=np.full(m, np.inf), h_l=h_l, x_l=x_l, x_u=x_u)
    fallback = res.x is None
    status, us = res.status, res.solve_us
    if fallback and known_safe:
        return CpfSolution(np.zeros(k), 0.0, status, us, fallback=True)
    if fallback:
        P2 = np.zeros((k + m, k + m))
        P2[:k, :k] = P
        P2[k:, k:] = 2.0 * FALLBACK_WEIGHT * np.eye(m)
        G2 = np.hstack([G, np.eye(m)])  # row + s_j >= bound
        res = solve_qp(P2, np.concatenate([c, np.zeros(m)]), G2, h_u=np.full(m, np.inf),
                       h_l=h_l, x_l=np.concatenate([x_l, np.zeros(m)]),
                       x_u=np.concatenate([x_u, np.full(m, np.inf)]))
        us += res.solve_us
        if res.x is None:  # keep the nominal value within the bound
            return CpfSolution(v0, 0.0, status, us, fallback=True)
    v = np.asarray(res.x[:k], float)
    barrier = dict(zip(ids, (G @ v - h_l).tolist(), strict=True))
    return CpfSolution(v, 0.0, status, us, [j for j, b in barrier.items() if b <= 1e-9],
                       barrier, fallback)
