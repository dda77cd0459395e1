"""Safe cooperative path following (CPF) of single integrators, thesis sec. 4.3 (4.24)-(4.34).

Pure math: numpy in, numpy out. Vehicle i: x_i_dot = u_i in R^2, path x_di(gamma_i) (arc length),
gamma_i_dot = theta_i (the outer-loop command, vartheta in the thesis). Two QPs in cascade
(Fig. 4.12), both solved with `shoal.control.qp.solve_qp`:

Outer cooperative QP (4.29)-(4.30), variables z = [theta_i, mu]:
    min (theta_i - v_d)^2 + p2 mu^2
    row 0 (CLF, if any neighbour is kept):
        Vc_dot + alpha2 Vc <= mu,  Vc = sum_j (gamma_i - gamma_hat_j)^2              (4.28)
        Vc_dot = sum_j 2 (gamma_i - gamma_hat_j)(theta_i - theta_hat_j)
    rows 1.. (one per kept neighbour j, in the order given):
        C_gamma_ij = n^T (grad x_di theta_i - grad x_dj theta_hat_j)
                     + beta2 (|x_di - x_dj| - D_s) >= 0,  n = (x_di - x_dj)/|x_di - x_dj|   (4.30)

Inner safe PF QP (4.26)-(4.27), variables z = [u_x, u_y, delta], optional |u_k| <= u_max:
    min |u_i|^2 + p1 delta^2
    row 0 (CLF): V_dot + alpha1 V <= delta,  V = 1/2 |e_i|^2, e_i = x_i - x_di(gamma_i),
        V_dot = e_i^T u_i - e_i^T grad x_di theta_i                                     (4.26)
    rows 1.. : C_ij = n^T (u_i - u_hat_j) + beta1 (|x_i - x_hat_j| - D_s) >= 0,
        n = (x_i - x_hat_j)/|x_i - x_hat_j|                                           (4.24)-(4.27)

Priority gating (4.32)-(4.34): the caller passes only the neighbours that vehicle i keeps; with
priorities those are the ones of higher priority (`higher_priority`), without (the ungated QPs
(4.26), (4.29)) all of them. The same set is used for the consensus sum and for the barriers.

Mutual pairs (both vehicles implement the barrier: the ungated QPs) [ours]: solved at the same
time, each vehicle only knows the other's PREVIOUS command, and (4.27)/(4.30) then form an
algebraic loop theta_i = K - theta_hat_j whose discrete iteration has eigenvalue -1: the rates
chatter between +v_d and -v_d at the deadlock, and both vehicles advance on the same step, each
counting on the other's retreat (measured: virtual points 0.5 % inside D_s). With
`reciprocal` (default) a mutual pair shares the barrier instead, each vehicle taking half,
without the estimate (reciprocal barrier certificates):
    n^T grad x_di theta_i >= -beta2/2 (|x_di - x_dj| - D_s),   n^T u_i >= -beta1/2 (h_ij);
the two rows add up to h_dot >= -beta h. One-sided pairs (gated, (4.33)-(4.34)) keep the thesis
rows with the estimates.

Delayed estimates (robust rows) [ours]: in lockstep vehicle i solves tick k with neighbour j's
PathInfo of tick k-1, extrapolated by its age; gamma_hat_j and x_hat_j are then exact, but j's
CURRENT rate theta_j(k) and command u_j(k) are not known (j solves at the same time). With
`accel_max` (path acceleration bound a, m/s^2) every vehicle keeps its rate and command within
one tick's change of its previous ones, |theta_i - theta_i(k-1)| <= a dt, |u_ik - u_ik(k-1)| <=
a_u dt per axis (a_u = `u_accel_max`), also in its fallbacks; a neighbour's estimate then
carries the bounds `theta_change` = a age and `u_change` = a_u age, and the one-sided rows take
the worst case of that change:
    n^T grad_i theta_i >= n^T grad_j theta_hat_j + |n^T grad_j| dtheta_j - beta2 h     (4.30r)
    n^T u_i >= n^T u_hat_j + |n|_1 du_j - beta1 h                                    (4.27r)
For straight paths, |p + dt w| >= |p| + dt n^T w (convexity of the norm) gives h(k+1) >=
(1 - beta dt) h(k) for every admissible theta_j(k), u_j(k): the discrete-time CBF condition.

A barrier row is reported active when C (the row's value minus its bound) is <= `active_tol` at
the solution (the thesis states no tolerance).

Fallbacks (documented safe commands), reported with `status` != "solved" and `fallback` = True:
if the outer QP has no solution (incompatible barrier rows, or rows against |theta| <=
theta_max), the least-violating rate is used: the same QP with a slack s_j >= 0 on every barrier
row, weighted by FALLBACK_WEIGHT (always feasible); if that fails too, theta_i = 0. If the
inner QP has none, u_i = 0 (the vehicle stops).

Note on the cost ||u_i||^2 of (4.26): with no feed-forward term the vehicle trails its virtual
point; on a straight path at speed theta the steady lag is L = (2 theta / (p1 alpha1))^(1/3).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from shoal.control.qp import solve_qp

FALLBACK_WEIGHT = 1e6  # weight of the barrier slacks in the outer fallback QP


@dataclass(frozen=True)
class CpfGains:
    """Gains of both QPs. The thesis states none of them (sec. 4.3.5); defaults are ours."""

    safety_distance: float = 1.0  # D_s, m
    v_d: float = 2.0  # desired path speed, m/s (sec. 4.3.5)
    p1: float = 100.0  # inner CLF slack weight
    alpha1: float = 10.0  # inner CLF rate, 1/s (alpha-bar_1)
    beta1: float = 2.0  # inner CBF rate, 1/s
    p2: float = 100.0  # outer CLF slack weight
    alpha2: float = 2.0  # consensus CLF rate, 1/s (alpha-bar_2)
    beta2: float = 2.0  # outer (virtual point) CBF rate, 1/s
    u_max: float = float("inf")  # per-axis speed bound in the inner QP, m/s
    theta_max: float = float("inf")  # |theta_i| bound in the outer QP, m/s
    active_tol: float = 1e-4  # |C| below which a barrier row counts as active, m/s
    reciprocal: bool = True  # mutual pairs share the barrier (see the module docstring)
    accel_max: float = float("inf")  # |theta(k) - theta(k-1)| <= accel_max dt, m/s^2 [ours]
    u_accel_max: float = float("inf")  # per-axis |u(k) - u(k-1)| <= u_accel_max dt, m/s^2


@dataclass
class NeighbourEstimate:
    """What vehicle i knows of neighbour j (Assumptions 6 and 7)."""

    id: int
    x: np.ndarray  # x_hat_j, position
    u: np.ndarray  # u_hat_j, velocity command
    gamma: float  # gamma_hat_j
    theta: float  # theta_hat_j = gamma_hat_j_dot
    x_d: np.ndarray  # x_dj(gamma_hat_j), its virtual point
    grad: np.ndarray  # grad x_dj(gamma_hat_j), its path tangent
    mutual: bool = False  # j also implements the barrier toward i (ungated pair)
    consensus: bool = True  # j is in the consensus sum (4.28) (False: barrier only)
    theta_change: float = 0.0  # bound on |theta_j(now) - theta_hat_j|, m/s (robust row 4.30r)
    u_change: float = 0.0  # per-axis bound on |u_j(now) - u_hat_j|, m/s (robust row 4.27r)
    extra_distance: float = 0.0  # m added to D_s in (4.27): j's reach while stale (stale.py)


@dataclass
class CpfSolution:
    """Result of one QP: `value` is theta_i (outer) or u_i (inner)."""

    value: np.ndarray
    slack: float  # mu (outer) or delta (inner); 0 on fallback
    status: str  # solve_qp status
    solve_us: float
    active: list[int] = field(default_factory=list)  # neighbour ids with active barrier rows
    barrier: dict[int, float] = field(default_factory=dict)  # C_ij or C_gamma_ij per id
    fallback: bool = False


def higher_priority(own_id: int, priorities: Mapping[int, int],
                    neighbour_ids: Iterable[int]) -> list[int]:
    """Neighbours vehicle `own_id` keeps under (4.32)-(4.34): those of higher priority. A
    neighbour whose priority is unknown is kept (conservative); if vehicle i's own priority is
    unknown, all are kept."""
    ids = sorted(neighbour_ids)
    if own_id not in priorities:
        return ids
    mine = priorities[own_id]
    return [j for j in ids if j not in priorities or priorities[j] > mine]


def closing_in(x_d: np.ndarray, grad: np.ndarray, estimates: list[NeighbourEstimate],
               near: float) -> tuple[list[int], bool]:
    """Kept neighbours whose virtual points are within `near` of x_di and coming closer, and
    whether they close in from both sides along the path (one pushes x_di forward, another
    back): then no theta_i keeps both barriers (4.30) for long."""
    ids, signs = [], set()
    xd0, xd1, g0, g1 = float(x_d[0]), float(x_d[1]), float(grad[0]), float(grad[1])
    for n in estimates:
        jx, jy = n.x_d.tolist()
        d0, d1 = xd0 - jx, xd1 - jy
        if math.hypot(d0, d1) < near:
            jg0, jg1 = n.grad.tolist()
            if (d0 * jg0 + d1 * jg1) * n.theta > 0:  # j's motion shrinks |x_di - x_dj|
                ids.append(n.id)
                along = d0 * g0 + d1 * g1
                signs.add(1.0 if along > 0 else -1.0 if along < 0 else 0.0)
    return ids, {1.0, -1.0} <= signs


def unit_xy(vx: float, vy: float, fx: float, fy: float) -> tuple[float, float, float]:
    """(n_x, n_y, |v|): v / |v|, or the unit fallback direction f when v is ~0 (then |v| is
    taken as 0), or [1, 0] when both are."""
    d = math.hypot(vx, vy)
    if d > 1e-12:
        return vx / d, vy / d, d
    f = math.hypot(fx, fy)
    if f > 1e-12:
        return fx / f, fy / f, 0.0
    return 1.0, 0.0, 0.0


def consensus_clf(gamma: float, neighbours: Sequence[NeighbourEstimate]) -> float:
    """V_ci = n (gamma_i - mean_j gamma_hat_j)^2 over the n kept neighbours: (4.28)/(4.32)
    less sum_j (gamma_hat_j - mean)^2, the part vehicle i cannot change [ours]. Same gradient in
    gamma_i; without that part the CLF row stays satisfiable at gamma_i = mean (with it, the
    row demands a rate ~ p2 V / dV/dgamma_i there, and the rate chatters between +-theta_max)."""
    if not neighbours:
        return 0.0
    mean = math.fsum(n.gamma for n in neighbours) / len(neighbours)
    return len(neighbours) * (gamma - mean) ** 2


def _rate_box(prev: float | None, change: float, bound: float) -> tuple[float, float]:
    """Bounds [-bound, bound] intersected with prev +- change (no previous value, or a change
    that is not finite: no rate bound)."""
    if prev is None:
        return -bound, bound
    if not math.isfinite(change):
        change = math.inf
    return max(-bound, prev - change), min(bound, prev + change)


def cooperative_rate(gamma: float, x_d: np.ndarray, grad: np.ndarray,
                     neighbours: Sequence[NeighbourEstimate], gains: CpfGains,
                     theta_prev: float | None = None, dt: float = 0.0) -> CpfSolution:
    """Outer cooperative QP (4.29)-(4.30) (or (4.34) when `neighbours` is the gated set):
    the path-variable rate theta_i. With `theta_prev` and finite `gains.accel_max`, theta_i
    stays within accel_max dt of it (always, also in the fallbacks)."""
    first = 1 if neighbours else 0
    m = first + len(neighbours)
    G, lo, hi = np.zeros((m, 2)), np.full(m, -np.inf), np.full(m, np.inf)
    if neighbours:
        # (4.28) Vc_dot + alpha2 Vc <= mu  ->  a theta - mu <= b - alpha2 Vc
        peers = [n for n in neighbours if n.consensus]
        # V_ci = n (gamma_i - gamma_bar)^2; Vc_dot = 2 n (gamma_i - gamma_bar)(theta_i - theta_bar)
        a = 2.0 * sum(gamma - n.gamma for n in peers)
        b = a * (math.fsum(n.theta for n in peers) / len(peers)) if peers else 0.0
        G[0, 0], G[0, 1] = a, -1.0
        hi[0] = b - gains.alpha2 * consensus_clf(gamma, peers)
    ids = []
    xd0, xd1, g0, g1 = float(x_d[0]), float(x_d[1]), float(grad[0]), float(grad[1])
    d_s = gains.safety_distance
    for r, n in enumerate(neighbours, first):
        # (4.30) n^T grad_i theta >= n^T grad_j theta_hat_j - beta2 (|x_di - x_dj| - D_s)
        jx, jy = n.x_d.tolist()
        jg0, jg1 = n.grad.tolist()
        n0, n1, d = unit_xy(xd0 - jx, xd1 - jy, g0 - jg0, g1 - jg1)
        if n.mutual and gains.reciprocal:
            lo[r] = -0.5 * gains.beta2 * (d - d_s)
        else:
            # (4.30r): worst case of j's rate change since its message
            ng = n0 * jg0 + n1 * jg1
            lo[r] = ng * n.theta + abs(ng) * n.theta_change - gains.beta2 * (d - d_s)
        G[r, 0] = n0 * g0 + n1 * g1
        ids.append(n.id)
    P = np.array([[2.0, 0.0], [0.0, 2.0 * gains.p2]])
    c = np.array([-2.0 * gains.v_d, 0.0])
    change = gains.accel_max * dt
    t_l, t_u = _rate_box(theta_prev, change, gains.theta_max)
    # theta_max yields to the rate bound (a rate left above it comes back at accel_max)
    r_l, r_u = _rate_box(theta_prev, change, np.inf)
    if t_l > t_u:
        t_l, t_u = r_l, r_u
    x_l, x_u = np.array([t_l, -np.inf]), np.array([t_u, np.inf])
    res = _solve(P, c, G, lo, hi, x_l, x_u)
    if res.x is None and np.isfinite(gains.theta_max):
        # theta_max yields to the barriers: a row needing |theta| > theta_max to stay safe wins
        us = res.solve_us
        res = _solve(P, c, G, lo, hi, np.array([r_l, -np.inf]), np.array([r_u, np.inf]))
        res.solve_us += us
    fallback = res.x is None
    if fallback:
        status, us = res.status, res.solve_us
        res = _relaxed(P, c, G, lo, hi, x_l, x_u, first=first)
        if res.x is None:  # theta = 0, or as close to it as the rate bound allows
            theta0 = float(np.clip(0.0, t_l, t_u))
            return CpfSolution(np.array(theta0), 0.0, status, us + res.solve_us, fallback=True)
        res.status, res.solve_us = status, us + res.solve_us
    theta = float(res.x[0])
    barrier = dict(zip(ids, (G[first:, 0] * theta - lo[first:]).tolist(), strict=True))
    return CpfSolution(np.array(theta), float(res.x[1]), res.status, res.solve_us,
                       _active(barrier, gains), barrier, fallback)


def _relaxed(P: np.ndarray, c: np.ndarray, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             x_l: np.ndarray, x_u: np.ndarray, first: int):
    """Outer QP with a slack s_j >= 0 added to each barrier row (rows[first:]), within the
    variable bounds x_l, x_u (theta_max and the rate bound)."""
    m = len(rows) - first
    if m == 0:
        return solve_qp(P, c, x_l=x_l, x_u=x_u)
    n = P.shape[0]
    P2 = np.zeros((n + m, n + m))
    P2[:n, :n] = P
    P2[n:, n:] = 2.0 * FALLBACK_WEIGHT * np.eye(m)
    G = np.zeros((len(rows), n + m))
    G[:, :n] = rows
    G[first:, n:] = np.eye(m)  # row + s_j >= rhs
    return solve_qp(P2, np.concatenate([c, np.zeros(m)]), G, h_u=hi, h_l=lo,
                    x_l=np.concatenate([x_l, np.zeros(m)]),
                    x_u=np.concatenate([x_u, np.full(m, np.inf)]))


def safe_pf_command(x: np.ndarray, x_d: np.ndarray, grad: np.ndarray, theta: float,
                    neighbours: Sequence[NeighbourEstimate], gains: CpfGains,
                    u_prev: np.ndarray | None = None, dt: float = 0.0) -> CpfSolution:
    """Inner safe PF QP (4.26)-(4.27) (or (4.33) when `neighbours` is the gated set): the
    velocity command u_i. With `u_prev` and finite `gains.u_accel_max`, each axis stays within
    u_accel_max dt of it; the fallback (u = 0) is then clipped to that box."""
    x0, x1, d0, d1 = float(x[0]), float(x[1]), float(x_d[0]), float(x_d[1])
    e0, e1 = x0 - d0, x1 - d1
    m = 1 + len(neighbours)
    G, lo, hi = np.zeros((m, 3)), np.full(m, -np.inf), np.full(m, np.inf)
    # (4.26) e^T u - delta <= e^T grad theta - alpha1 V,  V = 1/2 |e|^2
    G[0, 0], G[0, 1], G[0, 2] = e0, e1, -1.0
    hi[0] = (e0 * float(grad[0]) + e1 * float(grad[1])) * theta \
        - gains.alpha1 * 0.5 * (e0 * e0 + e1 * e1)
    ids = []
    d_s = gains.safety_distance
    for r, n in enumerate(neighbours, 1):
        # (4.27) n^T u >= n^T u_hat_j - beta1 (|x_i - x_hat_j| - D_s)
        jx, jy = n.x.tolist()
        jdx, jdy = n.x_d.tolist()
        n0, n1, d = unit_xy(x0 - jx, x1 - jy, d0 - jdx, d1 - jdy)
        if n.mutual and gains.reciprocal:
            lo[r] = -0.5 * gains.beta1 * (d - d_s)
        else:
            # (4.27r): worst case of j's command change since its message
            u0, u1 = n.u.tolist()[:2]
            lo[r] = (n0 * u0 + n1 * u1) + (abs(n0) + abs(n1)) * n.u_change \
                - gains.beta1 * (d - d_s - n.extra_distance)
        G[r, 0], G[r, 1] = n0, n1
        ids.append(n.id)
    P = np.diag([2.0, 2.0, 2.0 * gains.p1])
    change, u_max = gains.u_accel_max * dt, gains.u_max
    if u_prev is None:
        (l0, h0), (l1, h1) = (-u_max, u_max), (-u_max, u_max)
    else:
        l0, h0 = _rate_box(float(u_prev[0]), change, u_max)
        l1, h1 = _rate_box(float(u_prev[1]), change, u_max)
    x_l, x_u = np.array([l0, l1, -np.inf]), np.array([h0, h1, np.inf])
    res = _solve(P, np.zeros(3), G, lo, hi, x_l, x_u)
    if res.x is None:  # stop, or brake as hard as the rate bound allows
        u0 = np.clip(np.zeros(2), x_l[:2], x_u[:2])
        return CpfSolution(u0, 0.0, res.status, res.solve_us, fallback=True)
    u = res.x[:2]
    barrier = dict(zip(ids, (G[1:, :2] @ u - lo[1:]).tolist(), strict=True))
    return CpfSolution(u, float(res.x[2]), res.status, res.solve_us, _active(barrier, gains),
                       barrier)


def _active(barrier: dict[int, float], gains: CpfGains) -> list[int]:
    return sorted(j for j, c in barrier.items() if c <= gains.active_tol)


def _solve(P: np.ndarray, c: np.ndarray, G: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           x_l: np.ndarray | None = None, x_u: np.ndarray | None = None):
    if len(G):
        return solve_qp(P, c, G, h_u=hi, h_l=lo, x_l=x_l, x_u=x_u)
    return solve_qp(P, c, x_l=x_l, x_u=x_u)
