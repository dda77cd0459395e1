"""Sampled-data margins of the CBF rows from a bound (docs/safety.md "Sampled-data margins").

The command u is held over a control period T (zero-order hold) while a row
    dh/dt(t_k) + beta (h(t_k) - m) >= 0
is enforced only at the sample t_k. If d2h/dt2 >= -L2 along every admissible motion of the
hold, then h(t_k + s) >= (1 - beta s) h_k + s (beta m - s L2 / 2), so with
    m = T L2 / (2 beta),   beta T <= 1                                        (sampled margin)
h_k >= 0 gives h >= s (T - s) L2 / 2 >= 0 on the whole hold and h_{k+1} >= (1 - beta T) h_k
(the discrete-time CBF condition). One function per barrier family gives L2 and m:
  obstacle (4.3)-(4.5)   point p_eps of a unicycle outside a static ellipse
  lane (4.19)-(4.22)     unicycle ellipse against a B-spline lane limit
  vehicle (4.11)-(4.18)  two unicycle ellipses, the pair's shared row (cbf.vehicle_rows)
  cpf (4.24)-(4.30)      distance barrier of integrators (inner) and of virtual points (outer)
`margins_for_scenario` evaluates them for a resolved scenario (shoal.scenario.load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shoal.control.planner import inflate
from shoal.defaults import setting
from shoal.geometry.ellipse import Ellipse, box_corners, fit_to_box
from shoal.geometry.lanes import SplineCurve, lanes_from_scenario
from shoal.geometry.paths import Path, path_from_table


def sampled_margin(period: float, beta: float, l2: float) -> float:
    """m = T L2 / (2 beta) (module docstring); needs beta T <= 1 (else h_{k+1} can overshoot
    below 0 whatever m is)."""
    if not (period > 0 and beta > 0 and l2 >= 0):
        raise ValueError(f"sampled margin needs T > 0, beta > 0, L2 >= 0 (got {period}, "
                         f"{beta}, {l2})")
    if beta * period > 1.0:
        raise ValueError(f"beta T = {beta * period:.3g} > 1: the sampled row lets h overshoot "
                         "below 0 within one period; lower beta or raise the control rate")
    return period * l2 / (2.0 * beta)


def _grown_scale(period: float, rate: float, drift: float) -> float:
    """Largest scaled distance k over a hold on which k reaches 1, when dk/dt <= rate k + drift
    (Groenwall, either direction in time): (1 + drift T) exp(rate T)."""
    return (1.0 + drift * period) * math.exp(rate * period)


def obstacle_l2(period: float, v_abs: float, omega: float, eps_x: float,
                b_obstacle: float) -> float:
    """Bound on -d2h/dt2 for h(p_eps) = 1/2 d'Hd - 1/2 (4.3), static obstacle, unicycle holding
    |v| <= v_abs, |omega| <= omega: d2h = p'H p + (Hd).p_eps'' >= -|Hd| |omega| |p_eps'|,
    |p_eps'| = |[v, eps_x omega]| =: V, |Hd| <= k / b (k = sqrt(2h + 1)), k <= 1 + T V / b."""
    speed = math.hypot(v_abs, eps_x * omega)
    k = _grown_scale(period, 0.0, speed / b_obstacle)
    return k / b_obstacle * omega * speed


def _envelope(x_max: float, b_max: float, first: float, f_rr: float) -> float:
    """Bound on f_tr^2 / f_rr - |z'|^2 at a unique minimiser (the part of d2h/dt2 that the
    minimiser's motion adds), the lesser of two bounds: `first` >= |f_tr| dropping |z'|^2 >= 0,
    or f_tr = t.z' + B with |t.z'| <= |z'| <= x_max, |B| <= b_max (worst at |z'| = x_max)."""
    return min(first * first / f_rr, (x_max + b_max) ** 2 / f_rr - x_max * x_max)


def lane_l2(period: float, v_abs: float, omega: float, axes: np.ndarray,
            kappa_road: float) -> float:
    """Bound on -d2hs/dt2 for the lane barrier (4.19) of a unicycle ellipse [a, b] holding
    |v| <= v_abs, |omega| <= omega, the lane bending toward the vehicle with curvature at most
    kappa_road (1/m). In the scaled body frame z = Lambda^1/2 R' (B - p) (the ellipse is the
    unit circle, f = |z|^2 / 2 - 1/2) a lane point moves as z' = -omega M z - [v/a, 0],
    M = Lambda^1/2 S Lambda^-1/2 (M^2 = -I), and with a unique minimiser (scaled arc length r)
      d2h = |z'|^2 + z.z'' - f_tr^2 / f_rr,   z.z'' >= -omega^2 k^2 - |omega v| k / b,
      f_tr = 2 (-omega) z'M_s t + t.w = t.z' - omega z.M t,   f_rr >= 1 - k kappa_s,
      |z'M_s t| <= c k, c = (a^2 - b^2) / (2 a b),  |z.M t| <= (a / b) k,
      kappa_s = a^2 kappa_road / b (curvature in the scaled frame),
      k <= (1 + T v / a) exp(T omega a / b) over a hold on which k reaches 1."""
    a, b = float(max(axes)), float(min(axes))
    c = (a * a - b * b) / (2.0 * a * b)
    k = _grown_scale(period, omega * a / b, v_abs / a)
    kappa_s = a * a * max(kappa_road, 0.0) / b
    if k * kappa_s >= 1.0:
        raise ValueError(f"lane bends toward the road with radius {1 / kappa_road:.3g} m, below "
                         f"the scaled reach {k * a * a / b:.3g} m: its minimiser can jump "
                         "within one period and no margin of this form bounds the barrier")
    point = omega * omega * k * k + omega * v_abs * k / b
    x_max = omega * a / b * k + v_abs / a
    envelope = _envelope(x_max, omega * a / b * k, 2.0 * omega * c * k + v_abs / a,
                         1.0 - k * kappa_s)
    return point + max(envelope, 0.0)


def vehicle_l2(period: float, axes_i: np.ndarray, v_i: float, omega_i: float,
               axes_j: np.ndarray, v_j: float, omega_j: float) -> float:
    """Bound on -d2h/dt2 for the pair barrier h_ij = min_rho h_i(E_j(rho)) (4.11), both
    unicycles holding their commands (|v| <= v_*, |omega| <= omega_*); i is the vehicle whose
    ellipse gives the metric (cbf.vehicle_rows: the lower id). A point q of E_j in i's scaled
    body frame, z = Lambda_i^1/2 R_i' g, g = q - p_i:
      z' = Lambda^1/2 R_i' (g' - w_i S g),  z'' = Lambda^1/2 R_i' (g'' - 2 w_i S g' - w_i^2 g),
      q' = p_j' + w_j S (q - p_j),  q'' = w_j S p_j' - w_j^2 (q - p_j),  p'' = w S p',
    so (|H_i g| <= k / b_i, |q - p_j| <= a_j)
      z.z'' >= -w_i^2 k^2 - k / b_i (w_i v_i + w_j v_j + w_j^2 a_j + 2 w_i (v_j + w_j a_j)),
      |z'| <= w_i (a_i / b_i) k + v_i / a_i + (v_j + w_j a_j) / b_i =: X,
      f_tr = t.z' + dw z.M t (|.| <= dw (a_i / b_i) k), dw = |w_j - w_i|, f_rr >= 1 (E_j is
    convex and p_i outside it: the minimiser is unique), and the envelope bound of
    `_envelope` with the alternative |f_tr| <= 2 dw c_i k + v_i / a_i + (v_j + w_j |p_j - p_i|)
    / b_i, |p_j - p_i| <= a_i k + a_j."""
    a_i, b_i = float(max(axes_i)), float(min(axes_i))
    a_j = float(max(axes_j))
    c_i = (a_i * a_i - b_i * b_i) / (2.0 * a_i * b_i)
    dw = omega_i + omega_j
    drift = v_i / a_i + (v_j + omega_j * a_j) / b_i
    k = _grown_scale(period, omega_i * a_i / b_i, drift)
    point = omega_i * omega_i * k * k + k / b_i * (
        omega_i * v_i + omega_j * v_j + omega_j * omega_j * a_j
        + 2.0 * omega_i * (v_j + omega_j * a_j))
    x_max = omega_i * a_i / b_i * k + drift
    first = 2.0 * dw * c_i * k + v_i / a_i + (v_j + omega_j * (a_i * k + a_j)) / b_i
    return point + max(_envelope(x_max, dw * a_i / b_i * k, first, 1.0), 0.0)


def cpf_outer_l2(theta_max: float, curvature_i: float, curvature_j: float) -> float:
    """Bound on -d2h/dt2 for h = |x_di - x_dj| - D_s (4.24) with the rates theta held:
    d2h >= n.(x_di'' theta_i^2 - x_dj'' theta_j^2) (the norm is convex), arc-length paths."""
    if curvature_i == 0 and curvature_j == 0:
        return 0.0
    if not math.isfinite(theta_max):
        raise ValueError("curved CPF paths need a finite theta_max for a sampled-data margin")
    return (curvature_i + curvature_j) * theta_max * theta_max


# The inner CPF barrier (4.27) between integrators: with both commands held, x_i - x_j moves on
# a straight line and |.| is convex, so h(t_k + s) >= h_k + s dh/dt(t_k): L2 = 0, m = 0 when
# the row's u_hat_j is j's applied command (and the robust row 4.27r bounds the difference).
CPF_INNER_L2 = 0.0


def lane_road_curvature(curve: SplineCurve, road_points: np.ndarray, near: float = 10.0,
                        samples: int = 20001) -> float:
    """Largest curvature (1/m) with which `curve` bends toward the side the road lies on (the
    side of the `road_points`, e.g. samples of the vehicles' paths, within `near` m); both sides
    when points lie on both or none is near."""
    lo, hi = curve.domain
    r = np.linspace(lo, hi, samples)
    d1, d2 = curve.spline.derivative(1)(r), curve.spline.derivative(2)(r)
    pts = curve.spline(r)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3  # > 0: turns left
    road = np.atleast_2d(np.asarray(road_points, float))
    coarse = pts[::20]
    dist = np.linalg.norm(road[:, None, :] - coarse[None, :, :], axis=2)
    j = dist.argmin(axis=1) * 20
    rel = road - pts[j]
    side = np.sign(d1[j, 0] * rel[:, 1] - d1[j, 1] * rel[:, 0])[dist.min(axis=1) < near]
    sides = {float(s) for s in side if s != 0} or {1.0, -1.0}
    return max(0.0, max(float((s * kappa).max()) for s in sides))


def path_curvature(path: Path, samples: int = 2001) -> float:
    """max |d2 x_d / d gamma^2| (1/m) over the path (0 for a line)."""
    if not math.isfinite(path.length):
        g = np.linspace(0.0, 2.0 * math.pi * 1e3, samples)  # closed: one sweep is enough
    else:
        g = np.linspace(0.0, path.length, samples)
    return max(float(np.hypot(*path.curvature_vec(float(x)))) for x in g)


@dataclass
class SampledMargins:
    """Margins (h units, None where the family is absent) and what they do not cover."""

    period: float
    obstacle: float | None = None
    lane: float | None = None
    vehicle: float | None = None
    cpf_inner: float | None = None
    cpf_outer: float | None = None  # added to D_s of the outer barrier (4.30)
    l2: dict[str, float] = field(default_factory=dict)  # the bounds behind them
    unmodelled: list[str] = field(default_factory=list)  # scenario terms the bound assumes 0


def _box(params: dict[str, Any], world: dict[str, Any]) -> tuple[float, float]:
    v_max = float(params.get("v_max", world["v_max"]))
    v_min = float(params.get("v_min", world["v_min"]))
    return max(abs(v_min), abs(v_max)), abs(float(params.get("omega_max", world["omega_max"])))


def _unmodelled(sc: dict[str, Any]) -> list[str]:
    """Scenario terms the bounds take as 0 (disturbances, noise, lag) or as exact (neighbour
    states, for fleets)."""
    out = [f"world.{k}" for k in ("gust_sigma", "angular_disturbance", "noise_position",
                                  "noise_heading", "autopilot_tau")
           if float(setting(sc, f"world.{k}")) != 0]
    if any(float(x) != 0 for x in setting(sc, "world.current")):
        out.append("world.current")
    if len(sc["vehicles"]) < 2:
        return out
    if setting(sc, "run.mode") == "realtime":
        out.append("run.mode = realtime (a late command is held into the next period)")
    if float(setting(sc, "network.path_rate")) < float(sc["run"]["control_rate"]):
        out.append("network.path_rate < run.control_rate (neighbour state not exact)")
    if float(setting(sc, "network.latency")) > 0 or float(setting(sc, "network.jitter")) > 0 or \
            setting(sc, "network.loss").get("model", "none") != "none":
        out.append("network latency/jitter/loss (neighbour state not exact)")
    return out


def margins_for_scenario(sc: dict[str, Any]) -> SampledMargins:
    """Every barrier family's margin for a resolved scenario (shoal.scenario.load), from the
    controllers' own parameters and defaults (docs/safety.md), maximised over the fleet."""
    from shoal.geometry.body import vehicle_body

    period = 1.0 / float(sc["run"]["control_rate"])
    world = sc["world"]
    out = SampledMargins(period, unmodelled=_unmodelled(sc))
    vehicles = sc["vehicles"]
    params = [{**sc.get("controller", {}), **v.get("params", {})} for v in vehicles]
    road = [i for i, v in enumerate(vehicles) if v.get("controller") == "clf_cbf"]
    if road:
        axes = {i: vehicle_body(vehicles[i], sc, f"vehicles[{i}]").axes
                + float(params[i].get("margin", 0.1)) for i in road}
        boxes = {i: _box(params[i], world) for i in road}
        lanes = lanes_from_scenario(sc)
        if lanes:
            pts = np.vstack([_path_samples(path_from_table(vehicles[i]["path"], "path"))
                             for i in road])
            kappa = max(lane_road_curvature(c, pts) for c in lanes.values())
            l2 = max(lane_l2(period, *boxes[i], axes[i], kappa) for i in road)
            beta = min(float(params[i].get("beta_lane", 5.0)) for i in road)
            out.l2["lane"], out.lane = l2, sampled_margin(period, beta, l2)
        ids = sorted(road, key=lambda i: vehicles[i]["id"])
        pairs = [(i, j) for n, i in enumerate(ids) for j in ids[n + 1:]]
        if pairs:
            l2 = max(vehicle_l2(period, axes[i], *boxes[i], axes[j], *boxes[j])
                     for i, j in pairs)
            beta = min(float(params[i].get("beta_vehicle", 1.0)) for i in road)
            out.l2["vehicle"], out.vehicle = l2, sampled_margin(period, beta, l2)
    vessels = [i for i, v in enumerate(vehicles) if v.get("controller") == "safety_filter"]
    if vessels and sc.get("obstacles"):
        ratio_default = float(sc["safety"]["obstacle_axis_ratio"])
        l2 = 0.0
        beta = math.inf
        for i in vessels:
            p = params[i]
            eps_x = float(p.get("eps", [1.0, 0.0])[0])
            body = vehicle_body(vehicles[i], sc, f"vehicles[{i}]")
            reach = float(body.axes[0] + abs(eps_x - body.offset))  # SafetyFilter.reach
            ratio = float(p.get("axis_ratio", ratio_default))
            for ob in sc["obstacles"]:
                e = _grown_obstacle(ob, ratio, reach)
                l2 = max(l2, obstacle_l2(period, *_box(p, world), eps_x, float(min(e.axes))))
            beta = min(beta, float(p.get("beta", 1.0)))
        out.l2["obstacle"], out.obstacle = l2, sampled_margin(period, beta, l2)
    cpf = [i for i, v in enumerate(vehicles) if v.get("controller") == "cpf"]
    if len(cpf) > 1:
        out.l2["cpf_inner"], out.cpf_inner = CPF_INNER_L2, 0.0
        curv = max(path_curvature(path_from_table(vehicles[i]["path"], "path")) for i in cpf)
        theta_max = min(float(params[i].get("theta_max", math.inf)) for i in cpf)
        l2 = cpf_outer_l2(theta_max, curv, curv)
        beta2 = min(float(params[i].get("beta2", 2.0)) for i in cpf)
        out.l2["cpf_outer"], out.cpf_outer = l2, sampled_margin(period, beta2, l2)
    return out


def _path_samples(path: Path, n: int = 400) -> np.ndarray:
    return np.array([path.point(float(g)) for g in np.linspace(0.0, path.length, n)])


def _grown_obstacle(ob: dict[str, Any], ratio: float, reach: float) -> Ellipse:
    """The safety filter's model of an [[obstacles]] box: fitted (Fig. 4.2 remark), grown by
    the body's reach from p_eps (controllers/safety_filter.py, planner.inflate)."""
    corners = box_corners(np.asarray(ob["center"], float), float(ob["length"]),
                          float(ob["width"]), float(ob.get("heading", 0.0)))
    return inflate(fit_to_box(corners, ratio), reach)
