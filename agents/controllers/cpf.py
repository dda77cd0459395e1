"""CPF controller "cpf": safe cooperative path following of an integrator (thesis sec. 4.3).

Each step: the outer cooperative QP (4.29)/(4.34) gives the path-variable rate theta_i, the inner
safe PF QP (4.26)/(4.33) the velocity command u_i (`shoal.control.cpf`). Neighbour estimates
(Assumptions 6-7) come from the delivered PathInfo messages, predicted to the current time with
the neighbour's last rates: gamma_hat_j += gamma_dot_j age, x_hat_j += u_j age. Neighbour paths
come from the scenario (every vehicle's `path` table); a neighbour whose path is unknown is
described by its `extra` virtual point (xd, yd, tx, ty) if sent, else left out of the outer QP.

Priorities: `obs.priorities` (from the supervisor) if any, else the desired priorities of the
scenario (vehicle key `priority`, default: the vehicle id; larger = higher). With scenario
`priorities = false` no gating: the ungated QPs (4.26), (4.29) with every neighbour.

Stale information (docs/faults.md): a neighbour heard longer than `stale_after` ago (default
its on-time age: the PathInfo period or one control period, whichever is longer) is taken at its
last known position grown by its reach, sqrt(2) u_max age (plus the current), closing in at
that speed: the one-sided row (4.27r) with u_hat_j = 0, du_j = sqrt(2) u_max, D_s + reach.

Pair rows (docs/cpf.md, `shoal.control.cpf_shared`): with priorities, the gated QPs give a
nominal rate and command, computed toward what the higher-priority neighbours announced they
want (PathInfo extra free_rate, free_ux, free_uy); the applied ones are the closest that keep
the pair rows toward every neighbour: the half rows (4.30h)/(4.27h) (`pair_rows = "half"`,
default), which hold D_s with every vehicle deciding at the same time on estimates of any age
(the age grows the radius the rows are robust to; the nominal QPs then dead-reckon every
neighbour), or the shared rows (4.30s)/(4.27s) (`"shared"`), toward neighbours heard on time,
which need estimates exactly one tick old. `shared = false` restores the gated QPs alone.

Config ([controller] or the vehicle's params): v_d, p1, alpha1, beta1, p2, alpha2, beta2,
theta_max, active_tol, reciprocal, stale_after, shared, pair_rows, pair_rate; [cpf]
safety_distance (D_s, shared by the fleet); world.u_max bounds u.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ControlOutput, Neighbour, Observation, QPReport
from agents.params import optional, positive, read_params, spec_field
from agents.still import StillNeighbours, still_time
from shoal.control.cpf import (
    CpfGains,
    CpfSolution,
    NeighbourEstimate,
    closing_in,
    cooperative_rate,
    higher_priority,
    safe_pf_command,
)
from shoal.control.cpf_shared import half_command, half_rate, shared_command, shared_rate
from shoal.control.resync import separated_gamma
from shoal.control.stale import reach_radius
from shoal.defaults import setting
from shoal.errors import ScenarioError
from shoal.geometry.paths import Path, path_from_table
from supervisor.priority import desired_priorities

RELEASE_DISTANCE = 2.0  # x D_s: a trapped vehicle's swap ends this far from the other [ours]
PAIR_RATE = 10.0  # 1/s, beta of the pair rows (4.30h)/(4.27h), (4.30s)/(4.27s): docs/cpf.md [ours]
PAIR_ROWS = ("half", "shared")


@dataclass(frozen=True)
class CpfParams:
    """Parameters of "cpf" (docs/cpf.md, docs/scenarios.md); defaults are CpfGains'."""

    v_d: float = spec_field(CpfGains.v_d)
    p1: float = positive(CpfGains.p1)
    alpha1: float = positive(CpfGains.alpha1)
    beta1: float = positive(CpfGains.beta1)
    p2: float = positive(CpfGains.p2)
    alpha2: float = positive(CpfGains.alpha2)
    beta2: float = positive(CpfGains.beta2)
    theta_max: float = positive(CpfGains.theta_max)
    active_tol: float = positive(CpfGains.active_tol)
    reciprocal: bool = spec_field(CpfGains.reciprocal)
    accel_max: float = positive(CpfGains.accel_max)
    u_accel_max: float = positive(CpfGains.u_accel_max)
    stale_after: float | None = optional("positive")  # s; default: one PathInfo period
    shared: bool = spec_field(True)  # pair rows filter the gated QPs' values (docs/cpf.md)
    pair_rows: str = spec_field("half")  # "half" (4.30h)/(4.27h) or "shared" (4.30s)/(4.27s)
    pair_rate: float = positive(PAIR_RATE)


class CooperativePathFollowing:
    coordinated = True  # traits read by the vehicle loop (agents/controller.py)
    resync = True

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        if vehicle.get("model") != "integrator":
            raise ScenarioError(f"{key}.model", "controller 'cpf' needs model = 'integrator'")
        p = read_params(CpfParams, vehicle, scenario, key)
        d_s = float(setting(scenario, "cpf.safety_distance"))
        if not d_s > 0:
            raise ScenarioError("cpf.safety_distance", "must be positive")
        self.gains = CpfGains(
            safety_distance=d_s, v_d=p.v_d, p1=p.p1, alpha1=p.alpha1, beta1=p.beta1, p2=p.p2,
            alpha2=p.alpha2, beta2=p.beta2, u_max=float(setting(scenario, "world.u_max")),
            theta_max=p.theta_max, active_tol=p.active_tol, reciprocal=p.reciprocal,
            accel_max=p.accel_max, u_accel_max=p.u_accel_max)
        if "path" not in vehicle:
            raise ScenarioError(f"{key}.path", "required by controller 'cpf'")
        self.id = int(vehicle["id"])
        self.paths: dict[int, Path] = {}
        for i, v in enumerate(scenario["vehicles"]):
            if "path" in v:
                self.paths[int(v["id"])] = path_from_table(v.get("path", {}), f"vehicles[{i}].path")
        self.path = self.paths[self.id]
        self.desired = desired_priorities(scenario)
        dt = 1.0 / float(scenario["run"]["control_rate"])
        path_rate = float(setting(scenario, "network.path_rate"))
        self.gated = bool(scenario.get("priorities", True))
        if p.pair_rows not in PAIR_ROWS:
            raise ScenarioError(f"{key}.params.pair_rows",
                                f"expected one of {', '.join(PAIR_ROWS)}, got {p.pair_rows!r}")
        self.half = p.shared and self.gated and p.pair_rows == "half"
        # a neighbour is stale once its next PathInfo is overdue (docs/cpf.md); with the half
        # rows, which carry every estimate's age, the gated QPs only shape the nominal values
        # and dead-reckon every neighbour (docs/cpf.md "Half pair rows")
        if p.stale_after is not None:
            self.stale_after = p.stale_after
        else:
            self.stale_after = math.inf if self.half else max(1.0 / path_rate, dt) + 1e-6
        # integrator: each axis saturates at u_max (p_dot = sat(u)), plus the current
        self.current_speed = float(np.hypot(*setting(scenario, "world.current")))
        self.speed_limit = float(np.sqrt(2.0) * self.gains.u_max + self.current_speed)
        self.gamma = float(vehicle.get("gamma0", 0.0))
        self.overtaken: int | None = None  # neighbour this vehicle overtakes while trapped
        self.theta_prev: float | None = None  # last rate and command (rate bounds, 4.30r/4.27r)
        self.u_prev: np.ndarray | None = None
        self.shared, self.pair_rate = p.shared, p.pair_rate
        if self.pair_rate * dt >= 1.0:
            raise ScenarioError(f"{key}.params.pair_rate",
                                f"pair_rate x control period = {self.pair_rate * dt:.3g} must be "
                                "below 1 (docs/cpf.md)")

    def _estimate(self, n: Neighbour, t: float) -> tuple[NeighbourEstimate | None, float]:
        age = max(t - n.t, 0.0)
        gamma = n.gamma + n.gamma_dot * age
        u0, u1 = float(n.u[0]), float(n.u[1])
        u = np.array([u0, u1])
        x = np.array([float(n.pose[0]) + u0 * age, float(n.pose[1]) + u1 * age])
        stale = age > self.stale_after
        if n.id in self.paths:
            x_d, grad = self.paths[n.id].point(gamma), self.paths[n.id].tangent(gamma)
        elif all(k in n.extra for k in ("xd", "yd", "tx", "ty")):
            grad = np.array([n.extra["tx"], n.extra["ty"]])
            x_d = np.array([n.extra["xd"], n.extra["yd"]]) + grad * n.gamma_dot * age
        else:
            return None, gamma
        # (4.30r)/(4.27r): j's rate and command may have changed by up to a age since the
        # message (the fleet shares [controller], so j's bounds are ours); no bound: thesis rows
        a, a_u = self.gains.accel_max, self.gains.u_accel_max
        est = NeighbourEstimate(n.id, x, u, gamma, float(n.gamma_dot), x_d, grad,
                                theta_change=a * age if math.isfinite(a) else 0.0,
                                u_change=a_u * age if math.isfinite(a_u) else 0.0)
        if stale:
            # heard too long ago (docs/faults.md): anywhere within its reach of its last
            # position, moving toward us at its top speed; one-sided (it may not hear us)
            est.x, est.u = np.asarray(n.pose, float)[:2], np.zeros(2)
            est.u_change = self.speed_limit
            est.extra_distance = reach_radius(age, self.speed_limit)
        return est, gamma

    def _half_pair(self, n: Neighbour, t: float, dt: float, still: StillNeighbours | None = None
                   ) -> tuple[NeighbourEstimate, float, float] | None:
        """(estimate, r_d, r_x) for the half rows (docs/cpf.md "Half pair rows"): j's PathInfo
        of tick k0 carries its position and virtual point at k0 and the command and rate it
        holds over the next tick (A1), so one tick of dead reckoning is exact; each further
        tick (lost or late PathInfo) moves its position by at most speed_limit dt and its
        virtual point by at most theta_max |grad| dt (arc length), the radii r_x, r_d; a tick in
        which j is known still (`still`: its agent is gone) adds only the current's drift to
        r_x and nothing to r_d (docs/cpf.md "Dead neighbours")."""
        if n.id not in self.paths:
            return None
        age = max(t - n.t, 0.0)
        known = min(age, dt)
        missing = max(0.0, age - dt - 1e-9)
        # time in which j is known not to move (its agent gone: agents/still.py); a stopped
        # vehicle still drifts with the current
        still_x = still_d = 0.0
        if still is not None and missing > 0:
            t0 = n.t + dt
            still_x = still_time(still.vehicle.get(n.id, []), t0, t)
            still_d = still_time(still.gamma.get(n.id, []), t0, t)
        path = self.paths[n.id]
        gamma = n.gamma + n.gamma_dot * known
        x_d, grad = path.point(gamma), path.tangent(gamma)
        x = np.asarray(n.pose, float)[:2] + np.asarray(n.u, float)[:2] * known
        theta_max = self.gains.theta_max
        r_d = 0.0 if missing == 0 else \
            max(0.0, missing - still_d) * theta_max * float(np.hypot(*grad))
        if still is not None and n.id in still.rejoined:
            r_d = math.inf  # restarted since: its path variable was re-initialised
        r_x = 0.0 if missing == 0 else \
            max(0.0, missing - still_x) * self.speed_limit + still_x * self.current_speed
        est = NeighbourEstimate(n.id, x, np.asarray(n.u, float)[:2], gamma,
                                float(n.gamma_dot), x_d, grad)
        return est, r_d, r_x

    def resync_gamma(self, obs: Observation, consensus: float | None) -> float | None:
        """A restarted vehicle's gamma (`OwnResync`): the one closest to the consensus whose
        virtual point keeps D_s from every point each neighbour's virtual point can be at (its
        half rows' ball, `_half_pair`), `separated_gamma`. None (hold and retry) until every
        vehicle of the scenario has been heard (a neighbour not heard yet could be anywhere on
        its path), or when no such gamma is found."""
        if set(self.paths) - {self.id} - set(obs.neighbours):
            return None
        # each neighbour's virtual point is within r_d of its estimate (the half rows' ball)
        balls = [(hp[0].x_d, hp[1]) for n in obs.neighbours.values()
                 if (hp := self._half_pair(n, obs.t, obs.dt, obs.still)) is not None]
        return separated_gamma(self.path, float(consensus), [b[0] for b in balls],
                               self.gains.safety_distance,
                               float(getattr(self.path, "length", math.inf)),
                               radii=[b[1] for b in balls])

    def _pair_filtered(self, outer: CpfSolution, rate: CpfSolution, x: np.ndarray,
                       x_d: np.ndarray, grad: np.ndarray, inner_nb: list[NeighbourEstimate],
                       obs: Observation, command: Callable[[np.ndarray], CpfSolution]
                       ) -> tuple[float, CpfSolution, CpfSolution, np.ndarray, float]:
        """The pair-filtered rate `rate`, the nominal command (4.34) for it and that command
        through the pair command filter `command`: (theta, outer, inner, u_free,
        nominal_relaxed), the outer and inner solutions carrying both stages' times and the
        filters' status."""
        theta = float(rate.value)
        nominal = safe_pf_command(x, x_d, grad, theta, inner_nb, self.gains,
                                  u_prev=self.u_prev, dt=obs.dt)
        u_free = np.asarray(nominal.value, float)
        cmd = command(u_free)
        nominal_relaxed = float(outer.fallback) + float(nominal.fallback)
        outer = CpfSolution(rate.value, outer.slack, rate.status, outer.solve_us + rate.solve_us,
                            outer.active, outer.barrier, rate.fallback)
        inner = CpfSolution(np.asarray(cmd.value, float), nominal.slack, cmd.status,
                            nominal.solve_us + cmd.solve_us, nominal.active, nominal.barrier,
                            cmd.fallback)
        return theta, outer, inner, u_free, nominal_relaxed

    def _update_overtake(self, outer: CpfSolution, priorities: dict[int, int],
                         x_d: np.ndarray, grad: np.ndarray, obs: Observation,
                         estimates: list[NeighbourEstimate]) -> None:
        """Trapped (the gated outer QP has no solution, or active barrier rows push the
        virtual point both ways, the step before it has none): overtake the lowest-priority of the
        active higher-priority neighbours; release once its virtual point is RELEASE_DISTANCE
        D_s away."""
        if not self.gated:
            return
        if self.overtaken is not None:
            n = obs.neighbours[self.overtaken]
            if n.id in self.paths:
                far = np.hypot(*(x_d - self.paths[n.id].point(n.gamma)))
                if far > RELEASE_DISTANCE * self.gains.safety_distance:
                    self.overtaken = None
            return
        near = RELEASE_DISTANCE * self.gains.safety_distance
        closing, squeezed = closing_in(x_d, grad, estimates, near)
        cands = closing if squeezed else list(outer.active) if outer.fallback else []
        if cands:
            self.overtaken = min(cands, key=lambda j: priorities.get(j, -(10 ** 9)))

    def step(self, obs: Observation) -> ControlOutput:
        x = np.asarray(obs.pose, float)[:2]
        x0, x1 = float(x[0]), float(x[1])
        x_d, grad = self.path.point(self.gamma), self.path.tangent(self.gamma)
        priorities = obs.priorities or self.desired
        # trapped-vehicle swap [ours] (docs/cpf.md): a neighbour that overtakes me counts as
        # higher, the one I overtake as lower
        over_me = {j for j, n in obs.neighbours.items()
                   if n.extra.get("overtake", -1.0) == float(self.id)}
        if self.overtaken is not None and (self.overtaken not in obs.neighbours
                                           or self.overtaken in over_me):
            self.overtaken = None
        # the overtaken neighbour is dropped only once it acknowledges (extra yield_<my id>)
        acked = self.overtaken is not None and \
            obs.neighbours[self.overtaken].extra.get(f"yield_{self.id}", 0.0) > 0.5
        higher = set(higher_priority(self.id, priorities, obs.neighbours)) | over_me
        if acked:
            higher.discard(self.overtaken)
        kept = higher if self.gated else set(obs.neighbours)
        outer_nb, inner_nb, pairs, gammas, dists = [], [], [], [], []
        half_d: list[tuple[NeighbourEstimate, float]] = []
        half_x: list[tuple[NeighbourEstimate, float]] = []
        for j in sorted(obs.neighbours):
            nb = obs.neighbours[j]
            est, gamma_j = self._estimate(nb, obs.t)
            gammas.append(gamma_j)
            dists.append(math.hypot(x0 - float(nb.pose[0]), x1 - float(nb.pose[1])))
            if self.half:
                # (4.30h)/(4.27h) toward every neighbour, heard on time or not
                if (hp := self._half_pair(nb, obs.t, obs.dt, obs.still)) is not None:
                    half_d.append((hp[0], hp[1]))
                    half_x.append((hp[0], hp[2]))
            if est is None:
                continue
            fresh = obs.t - nb.t <= self.stale_after
            if self.gated and fresh and self.shared:
                pairs.append(est)  # (4.30s)/(4.27s) with its previous rate and command
                # the gated rows (4.33)-(4.34) toward what j announced it wants
                u0, u1 = est.u.tolist()
                est = NeighbourEstimate(
                    est.id, est.x, np.array([nb.extra.get("free_ux", u0),
                                             nb.extra.get("free_uy", u1)]),
                    est.gamma, float(nb.extra.get("free_rate", est.theta)), est.x_d, est.grad,
                    est.mutual, est.consensus, est.theta_change, est.u_change,
                    est.extra_distance)
            if j not in kept:
                continue
            # j also implements the barrier toward i unless it has the higher known priority
            # (or has not been heard lately: then it may not hear us either)
            est.mutual = (not self.gated or self.id not in priorities
                          or j not in priorities) and fresh
            outer_nb.append(est)
            inner_nb.append(est)
        outer = cooperative_rate(self.gamma, x_d, grad, outer_nb, self.gains,
                                 theta_prev=self.theta_prev, dt=obs.dt)
        theta_free = float(outer.value)
        outer_free = outer  # the gated rate before any pair filter (trapped detection)
        inner = None
        relaxed = {"nominal_relaxed": 0.0}
        if half_d:
            # half pair rows (docs/cpf.md): each vehicle keeps its half of h_dot >= -beta h
            # on estimates of any age; theta = 0 and u = 0 keep them, so they cannot conflict
            rate = half_rate(theta_free, x_d, grad, half_d, self.pair_rate,
                             self.gains.safety_distance, self.gains.theta_max)
            theta, outer, inner, u_free, relaxed["nominal_relaxed"] = self._pair_filtered(
                outer, rate, x, x_d, grad, inner_nb, obs,
                lambda u: half_command(u, x, half_x, self.pair_rate,
                                       self.gains.safety_distance, self.gains.u_max))
        elif pairs and self.theta_prev is not None and self.u_prev is not None:
            # shared pair rows (docs/cpf.md): the gated QPs give the nominal rate and command
            # (their rows toward higher vehicles only shape it: a nominal without a solution
            # takes its least-violating value and is counted in `nominal_relaxed`); D_s is
            # kept by the pair rows, which the applied values always satisfy unless reported
            rate = shared_rate(theta_free, x_d, grad, pairs, self.pair_rate,
                               self.gains.safety_distance, self.theta_prev)
            u_prev = self.u_prev
            theta, outer, inner, u_free, relaxed["nominal_relaxed"] = self._pair_filtered(
                outer, rate, x, x_d, grad, inner_nb, obs,
                lambda u: shared_command(u, x, pairs, self.pair_rate,
                                         self.gains.safety_distance, u_prev, self.gains.u_max))
        else:
            theta = theta_free
            inner = safe_pf_command(x, x_d, grad, theta, inner_nb, self.gains,
                                    u_prev=self.u_prev, dt=obs.dt)
            u_free = np.asarray(inner.value, float)
        self.theta_prev, self.u_prev = theta, np.asarray(inner.value, float).copy()
        self._update_overtake(outer_free, priorities, x_d, grad, obs, outer_nb)
        failed = [r.status for r in (outer, inner) if r.status != "solved"]
        report = QPReport(status=failed[0] if failed else "solved",
                          solve_us=outer.solve_us + inner.solve_us,
                          active=inner.active, active_gamma=outer.active,
                          fallback=outer.fallback or inner.fallback)
        values = {
            "gamma": self.gamma, "gamma_dot": theta, "path_speed": theta,
            "path_error": float(np.hypot(*(x - x_d))),
            "consensus_error": max((abs(self.gamma - g) for g in gammas), default=0.0),
            "mu": outer.slack, "delta": inner.slack,
            "priority": float(priorities.get(self.id, self.desired[self.id])),
            "n_active": float(len(inner.active)), "n_active_gamma": float(len(outer.active)),
            "overtake": float(-1 if self.overtaken is None else self.overtaken),
            **relaxed,
        }
        if dists:
            values["min_distance"] = min(dists)
        out = ControlOutput(u=np.asarray(inner.value, float).copy(), gamma=self.gamma,
                            gamma_dot=theta, values=values, qp=report,
                            path_extra={"xd": float(x_d[0]), "yd": float(x_d[1]),
                                        "tx": float(grad[0]), "ty": float(grad[1]),
                                        "overtake": float(-1 if self.overtaken is None
                                                          else self.overtaken),
                                        "free_rate": theta_free, "free_ux": float(u_free[0]),
                                        "free_uy": float(u_free[1]),
                                        **{f"yield_{j}": 1.0 for j in over_me}})
        self.gamma += theta * obs.dt
        return out
