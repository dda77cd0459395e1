"""CBF safety filter (4.5) and CLF-CBF path-following QP (4.23) for unicycles u = [v_f, omega].

Every barrier becomes one row `a . u + b >= 0` (a `BarrierRow`), built once per family:
  obstacle (4.3)-(4.5):  a = (R(phi) Delta_eps)' grad h_i(p_eps),  b = beta h_i(p_eps)
  vehicle  (4.17)-(4.18): a = [dh/dp_i . t_i, dh/dphi_i],  b = beta h / 2, with h the pair's
                          common barrier h_lo,hi (each vehicle takes half, `vehicle_rows`)
  lane     (4.21)-(4.22): a = [dhs_ik/dp_i . t_i, dhs_ik/dphi_i],  b = beta hs_ik
(t = [cos phi, sin phi]).
Sampled data (docs/safety.md "Sampled-data margins"): the command is held for a control period,
so h can dip between samples. A row's b uses h - h_margin instead of h (the obstacle and vehicle
rows: a constant offset), and a row may carry a command-scaled margin g rho(u),
  a . u + b - g rho(u) >= 0,   rho(u) = max(|v_f| / v_bar, |omega| / omega_bar)   (gauge)
(v_bar, omega_bar the input box's largest |v_f|, |omega|; the lane rows: g = beta m with m the
derived margin of the box, sampled_margin.py). The bound -d2h/dt2 <= L2 of a command with
|v_f| <= rho v_bar, |omega| <= rho omega_bar is at most rho^2 L2_box <= rho L2_box (every term
of lane_l2 is a product of two rates, with the box's k_bar and f_rr), so g rho(u) covers the
held command's own dip, and a
stopped vehicle (rho = 0, nothing moves) needs no margin: u = 0 satisfies every gauge row with
h >= 0. In the QPs rho is a variable r with |v_f| <= r v_bar, |omega| <= r omega_bar.

Safety-filter QP (4.5), x = u:
  min ||u - u_pf||^2   s.t.  -a_i . u <= b_i  (rows in the given order),  u_min <= u <= u_max
  If u_pf already satisfies every row, the QP is skipped: status "bypass", u = u_pf.
CLF-CBF QP (4.23), x = [v_f, omega, mu]:
  min ||u||^2 + q mu^2  s.t.  row 0: [e' R Delta_eps, -1] x <= -alpha V + e' grad p_d gamma_dot
                              rows 1..: -[a_i, 0] x <= b_i,   u_min <= u <= u_max, mu free
The input box is inside the QP (not a saturation after it), so a solved command satisfies the
barrier rows as applied.

Fallback (QP infeasible or failed), `least_violating`; it never softens a lane or obstacle row:
* "hard_rows": a second QP without the CLF that keeps every lane and obstacle row hard and
  relaxes only the vehicle rows (built on neighbour estimates): u_fb = argmax_u min_vehicle
  (a_i . u + b_i) subject to the hard rows and the input box;
* "stop": when that has no solution (a hard row is already violated) or there are no vehicle
  rows to relax: u = clip([0, 0]). Stopping keeps every static barrier (lanes, obstacles) at
  its value: nothing moves relative to it.
The result says status "fallback" and which of the two in `QPOutcome.fallback`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from shoal.control.pf import delta_eps, offset_point
from shoal.control.qp import solve_qp
from shoal.geometry.ellipse import Ellipse, pair_barrier, pair_barrier_terms
from shoal.geometry.frames import rot
from shoal.geometry.lanes import SplineCurve, lane_barrier_terms

ACTIVE_TOL = 1e-6  # a row with a.u + b below this is reported active


@dataclass(frozen=True)
class BarrierRow:
    a: np.ndarray  # coefficients of [v_f, omega]
    b: float
    h: float  # barrier value
    id: int
    kind: str  # "obstacle" | "vehicle" | "lane"
    g: float = 0.0  # coefficient of the command gauge rho(u): a . u + b - g rho(u) >= 0


@dataclass
class QPOutcome:
    u: np.ndarray
    status: str  # "bypass" | "solved" | "fallback"
    solve_us: float
    qp_status: str  # the solver's status ("" for a bypass)
    active: list[int] = field(default_factory=list)  # indices of active rows
    mu: float = 0.0  # CLF relaxation (4.23)
    fallback: str = ""  # "" | "hard_rows" | "stop" (module docstring)


def obstacle_rows(pose: np.ndarray, eps: np.ndarray, obstacles: dict[int, Ellipse],
                  beta: float, h_margin: float = 0.0) -> list[BarrierRow]:
    """(4.3)-(4.5): grad h_i(p_eps)' R(phi) Delta_eps u + beta (h_i(p_eps) - h_margin) >= 0."""
    p_eps = offset_point(pose, eps)
    m = rot(pose[2]) @ delta_eps(eps)
    rows = []
    for oid, e in obstacles.items():
        h = e.barrier(p_eps)
        rows.append(BarrierRow(m.T @ e.gradient(p_eps), beta * (h - h_margin), h, oid,
                               "obstacle"))
    return rows


def vehicle_rows(own_id: int, pose: np.ndarray, axes: np.ndarray,
                 neighbours: dict[int, tuple[np.ndarray, np.ndarray]],
                 beta: float, h_margin: float = 0.0) -> list[BarrierRow]:
    """(4.17)-(4.18) shared between the pair, for neighbours j -> (pose_j, axes_j).

    Both vehicles of a pair use the same barrier, h = h_lo,hi (4.11) with lo < hi by id, and
    each takes half of the decay budget: dh/dx_i . u_i + beta (h - h_margin) / 2 >= 0. The two
    rows add up to (4.18) whatever the other vehicle does now, so no vehicle relies on a stale
    neighbour command (the decentralized split of Wang, Ames and Egerstedt 2017), and u_i = 0
    satisfies every row while h >= h_margin.
    """
    t_i = np.array([np.cos(pose[2]), np.sin(pose[2])])
    rows = []
    for jid, (pose_j, axes_j) in neighbours.items():
        if own_id < jid:
            h, _, gx, gy, dphi, _ = pair_barrier_terms(pose, axes, pose_j, axes_j)
            dp = np.array([-gx, -gy])  # dh/dp_i
        else:
            h, _, gx, gy, _, dphi = pair_barrier_terms(pose_j, axes_j, pose, axes)
            dp = np.array([gx, gy])  # dh/dp_j
        rows.append(BarrierRow(np.array([dp @ t_i, dphi]), 0.5 * beta * (h - h_margin), h, jid,
                               "vehicle"))
    return rows


def stale_vehicle_rows(pose: np.ndarray, axes: np.ndarray,
                       neighbours: dict[int, tuple[np.ndarray, np.ndarray]],
                       beta: float, h_margin: float = 0.0) -> list[BarrierRow]:
    """Rows toward neighbours heard too long ago (docs/faults.md "Stale information"),
    j -> (last pose_j, axes_j grown by everything j can reach until the next step).

    A stale neighbour may not see this vehicle either, so nothing of the decay is left to it
    (full beta, no split): dh/dx_i . u_i + beta (h - h_margin) >= 0 toward a set that holds j
    over the whole step. (Adding the set's growth as dh/dt makes the row infeasible even far
    away: the grown ellipse's relative growth rate, not its distance, sets that term.)
    """
    if not neighbours:
        return []
    t_i = np.array([np.cos(pose[2]), np.sin(pose[2])])
    rows = []
    for jid, (pose_j, axes_j) in neighbours.items():
        # h_ji (4.11) measures this vehicle's boundary against j's grown set, so a set that
        # has grown over the whole vehicle reads h < 0 (h_ij would read h > 0 there)
        pb = pair_barrier(pose_j, axes_j, pose, axes)
        rows.append(BarrierRow(np.array([pb.dh_dpj @ t_i, pb.dh_dphij]),
                               beta * (pb.h - h_margin), pb.h, jid, "vehicle"))
    return rows


def lane_rows(pose: np.ndarray, axes: np.ndarray, lanes: dict[int, SplineCurve],
              beta: float, h_margin: float = 0.0, scaled_margin: float = 0.0
              ) -> list[BarrierRow]:
    """(4.21)-(4.22): hs_ik dot + beta (hs_ik - h_margin - scaled_margin rho(u)) >= 0
    (rho: the command gauge, module docstring)."""
    if not lanes:
        return []
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    rows = []
    g = beta * scaled_margin
    for lid, (h, _, gx, gy, dphi) in zip(lanes, lane_barrier_terms(tuple(lanes.values()), pose,
                                                                   axes), strict=True):
        a = np.array([gx * c + gy * s, dphi])  # (4.21)
        rows.append(BarrierRow(a, beta * (h - h_margin), h, lid, "lane", g))
    return rows


def _stack(rows: list[BarrierRow]) -> tuple[np.ndarray, np.ndarray]:
    if not rows:
        return np.zeros((0, 2)), np.zeros(0)
    return np.array([r.a for r in rows]), np.array([r.b for r in rows])


def _scales(u_min: np.ndarray, u_max: np.ndarray) -> tuple[float, float]:
    """v_bar, omega_bar of the command gauge rho (module docstring)."""
    return max(-float(u_min[0]), float(u_max[0])), max(-float(u_min[1]), float(u_max[1]))


def _gauge_rho(u: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> float:
    v_bar, w_bar = _scales(u_min, u_max)
    return max(abs(float(u[0])) / v_bar if v_bar > 0 else 0.0,
               abs(float(u[1])) / w_bar if w_bar > 0 else 0.0)


def _gauged(rows: list[BarrierRow]) -> bool:
    return any(r.g > 0 for r in rows)


def _row_block(rows: list[BarrierRow], n: int, r_col: int | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """-a . u + g r <= b for each row, in an n-variable QP with u first and r in r_col."""
    A, b = _stack(rows)
    G = np.zeros((len(rows), n))
    G[:, :2] = -A
    if r_col is not None and rows:
        G[:, r_col] = [r.g for r in rows]
    return G, b


def _gauge_block(n: int, r_col: int, u_min: np.ndarray, u_max: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """|v_f| <= r v_bar, |omega| <= r omega_bar (r >= rho(u))."""
    v_bar, w_bar = _scales(u_min, u_max)
    G = np.zeros((4, n))
    G[0, 0], G[1, 0], G[2, 1], G[3, 1] = 1.0, -1.0, 1.0, -1.0
    G[:2, r_col], G[2:, r_col] = -v_bar, -w_bar
    return G, np.zeros(4)


def _active(rows: list[BarrierRow], u: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
            ) -> list[int]:
    if not rows:
        return []
    u0, u1 = float(u[0]), float(u[1])
    rho = _gauge_rho(u, u_min, u_max)
    return [k for k, r in enumerate(rows)
            if float(r.a[0]) * u0 + float(r.a[1]) * u1 + r.b - r.g * rho <= ACTIVE_TOL]


def least_violating(rows: list[BarrierRow], u_min: np.ndarray, u_max: np.ndarray
                    ) -> tuple[np.ndarray, str]:
    """Fallback (module docstring): ("hard_rows") argmax_u min over the vehicle rows of
    (a_i u + b_i) in the box with every lane and obstacle row hard, x = [v_f, omega, t (, r)]:
    min -t + 1e-6 ||u||^2 + 1e-6 t^2  s.t.  t - a_i u <= b_i (vehicle rows),
    -a_k u + g_k r <= b_k (hard rows), u_min <= u <= u_max; ("stop") u = 0 when there is no
    vehicle row to relax or that QP has no solution. Returns (u, which)."""
    stop = np.clip(np.zeros(2), u_min, u_max)
    soft = [r for r in rows if r.kind == "vehicle"]
    hard = [r for r in rows if r.kind != "vehicle"]
    if not soft:
        return stop, "stop"
    r_col = 3 if _gauged(hard) else None
    n = 4 if r_col is not None else 3
    A, b = _stack(soft)
    G = np.zeros((len(soft), n))
    G[:, :2], G[:, 2] = -A, 1.0
    h_u = b
    if hard:
        G_h, b_h = _row_block(hard, n, r_col)
        G, h_u = np.vstack([G, G_h]), np.r_[h_u, b_h]
    if r_col is not None:
        G_g, h_g = _gauge_block(n, r_col, u_min, u_max)
        G, h_u = np.vstack([G, G_g]), np.r_[h_u, h_g]
    c = np.zeros(n)
    c[2] = -1.0
    x_l, x_u = np.r_[u_min, -np.inf], np.r_[u_max, np.inf]
    if r_col is not None:
        x_l, x_u = np.r_[x_l, 0.0], np.r_[x_u, np.inf]
    res = solve_qp(np.diag([1e-6] * n), c, G=G, h_u=h_u, x_l=x_l, x_u=x_u)
    if res.x is None:
        return stop, "stop"
    return np.clip(res.x[:2], u_min, u_max), "hard_rows"


def safety_filter(u_pf: np.ndarray, rows: list[BarrierRow], u_min: np.ndarray,
                  u_max: np.ndarray) -> QPOutcome:
    """(4.5): the command closest to u_pf that satisfies every barrier row."""
    if _gauged(rows):
        raise ValueError("safety_filter takes rows without a command-scaled margin (g = 0)")
    u_pf = np.clip(np.asarray(u_pf, float), u_min, u_max)
    A, b = _stack(rows)
    if (A @ u_pf + b >= 0).all():
        return QPOutcome(u_pf, "bypass", 0.0, "")
    res = solve_qp(2 * np.eye(2), -2 * u_pf, G=-A, h_u=b, x_l=u_min, x_u=u_max)
    if res.x is None:
        return _fallback(rows, u_min, u_max, res.solve_us, res.status)
    u = np.clip(res.x, u_min, u_max)
    return QPOutcome(u, "solved", res.solve_us, res.status, _active(rows, u, u_min, u_max))


def clf_row(e: np.ndarray, pose: np.ndarray, eps: np.ndarray, grad_pd: np.ndarray,
            gamma_dot: float, alpha: float) -> tuple[np.ndarray, float]:
    """CLF (4.6)-(4.7) with inertial e = p_eps - p_d: V dot = e' R Delta_eps u - e' grad p_d
    gamma_dot <= -alpha V + mu, as (a, rhs) with a . u - mu <= rhs."""
    V = 0.5 * float(e @ e)
    a = e @ rot(pose[2]) @ delta_eps(eps)
    return a, -alpha * V + float(e @ grad_pd) * gamma_dot


@functools.lru_cache(maxsize=64)
def _clf_cbf_cost(q: float, gauged: bool) -> np.ndarray:
    """P of (4.23): diag(2, 2, 2 q (, 1e-6 for r)), built once per (q, gauge); read only."""
    P = np.diag([2.0, 2.0, 2.0 * q] + ([1e-6] if gauged else []))
    P.flags.writeable = False
    return P


def clf_cbf_qp(clf: tuple[np.ndarray, float], rows: list[BarrierRow], q: float,
               u_min: np.ndarray, u_max: np.ndarray) -> QPOutcome:
    """(4.23) with x = [v_f, omega, mu (, r)]; row order: CLF, then `rows` (then the gauge
    rows of r when a row has a command-scaled margin)."""
    gauged = _gauged(rows)
    n = 4 if gauged else 3
    k = len(rows)
    m = 1 + k + (4 if gauged else 0)
    G, h_u = np.zeros((m, n)), np.zeros(m)  # filled row by row as _row_block/_gauge_block
    a_clf = clf[0]
    G[0, 0], G[0, 1], G[0, 2] = float(a_clf[0]), float(a_clf[1]), -1.0
    h_u[0] = clf[1]
    for i, r in enumerate(rows, 1):
        G[i, 0], G[i, 1] = -float(r.a[0]), -float(r.a[1])
        if gauged:
            G[i, 3] = r.g
        h_u[i] = r.b
    P = _clf_cbf_cost(q, gauged)
    lo0, lo1, hi0, hi1 = float(u_min[0]), float(u_min[1]), float(u_max[0]), float(u_max[1])
    if gauged:
        v_bar, w_bar = max(-lo0, hi0), max(-lo1, hi1)
        g = 1 + k
        G[g, 0], G[g + 1, 0], G[g + 2, 1], G[g + 3, 1] = 1.0, -1.0, 1.0, -1.0
        G[g, 3] = G[g + 1, 3] = -v_bar
        G[g + 2, 3] = G[g + 3, 3] = -w_bar
        x_l = np.array([lo0, lo1, -np.inf, 0.0])
        x_u = np.array([hi0, hi1, np.inf, np.inf])
    else:
        x_l, x_u = np.array([lo0, lo1, -np.inf]), np.array([hi0, hi1, np.inf])
    res = solve_qp(P, np.zeros(n), G=G, h_u=h_u, x_l=x_l, x_u=x_u)
    if res.x is None:
        return _fallback(rows, u_min, u_max, res.solve_us, res.status)
    x0, x1 = res.x[:2].tolist()
    u = np.array([min(max(x0, lo0), hi0), min(max(x1, lo1), hi1)])  # np.clip
    return QPOutcome(u, "solved", res.solve_us, res.status, _active(rows, u, u_min, u_max),
                     float(res.x[2]))


def _fallback(rows: list[BarrierRow], u_min: np.ndarray, u_max: np.ndarray, solve_us: float,
              qp_status: str) -> QPOutcome:
    u, which = least_violating(rows, u_min, u_max)
    return QPOutcome(u, "fallback", solve_us, qp_status, _active(rows, u, u_min, u_max),
                     fallback=which)
