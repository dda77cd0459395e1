"""`shoal simulate PROBLEM.toml --controller ...`: one closed-loop run (RK4, in process)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from shoal.control.rk4 import rk4
from shoal.equilibria.analysis import analyse
from shoal.equilibria.compatibility import compatible_hessian
from shoal.equilibria.controllers import (
    AdaptiveCLF,
    ControlFailure,
    nominal_control,
    rotating_from_problem,
)
from shoal.equilibria.problem_file import load_problem
from shoal.equilibria.simulator import ended_at
from shoal.errors import ScenarioError, ShoalError

END_TOL = 1e-2  # distance to call a final state "at" the origin or an equilibrium
ROTATING_END_TOL = 0.1  # radius of the neighbourhood the rotating CLF reaches (sec. 5.2.2 (a))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("simulate", help="simulate a CLF-CBF controller on a problem")
    p.add_argument("problem", help="PROBLEM.toml")
    p.add_argument("--controller", required=True, choices=("nominal", "adaptive", "rotating"))
    p.add_argument("--x0", required=True, help="initial state X,Y[,Z]")
    p.add_argument("--duration", type=float, help="seconds (default [simulate].duration)")
    p.add_argument("--plot", metavar="OUT.png", help="trajectory plot")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    pf = load_problem(args.problem)
    pr = pf.problem
    try:
        x0 = np.array([float(v) for v in args.x0.split(",")])
    except ValueError:
        raise ScenarioError("--x0", f"expected comma-separated numbers, got {args.x0!r}") from None
    if x0.size != pr.n:
        raise ScenarioError("--x0", f"expected {pr.n} components, got {x0.size}")
    if np.any(pr.barrier_values(x0)[0] < 0):
        raise ScenarioError("--x0", "starts inside an unsafe set (Assumption 8)")
    duration = args.duration if args.duration is not None else pf.simulate["duration"]
    if not duration > 0:
        raise ScenarioError("--duration", "must be > 0")
    dt = pf.simulate["dt"]
    steps = max(1, int(round(duration / dt)))
    try:
        if args.controller == "nominal":
            traj = rk4(lambda x: pr.A @ (x - pr.clf_center) + pr.B @ nominal_control(pr, x),
                       x0, dt, steps)
        elif args.controller == "adaptive":
            Hs = tuple(compatible_hessian(pr, i, pf.adaptive["safe_tol"]).H
                       for i in range(len(pr.cbf_hessians)))
            ad = AdaptiveCLF(pr, Hs, pf.adaptive["kappa"])
            traj = rk4(ad.rhs, ad.initial_state(x0), dt, steps)[:, :pr.n]
        else:
            try:
                rot = rotating_from_problem(pr, pf.rotating)
            except ValueError as exc:
                raise ScenarioError("--controller", str(exc), args.problem) from None
            traj = rk4(rot.rhs, np.concatenate([x0, [0.0]]), dt, steps)[:, :pr.n]
    except ControlFailure as exc:
        raise ShoalError(f"{args.problem}: {exc}") from None
    eqs = [p for c in analyse(pr).cbfs for p in c.points]
    # the rotating CLF only reaches a neighbourhood of the origin (D(0, Q) = 0 < eps, sec. 5.2)
    tol = ROTATING_END_TOL if args.controller == "rotating" else END_TOL
    end = ended_at(traj[-1], pr.clf_center, [p.x for p in eqs], tol)
    if isinstance(end, int):
        e = eqs[end]
        end = {"x": [float(v) for v in e.x], "stable": e.stable}
    out = {"final_state": [float(v) for v in traj[-1]],
           "min_barrier": float(pr.barrier_values(traj).min()), "ended_at": end}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"final state: {out['final_state']}")
        print(f"min barrier: {out['min_barrier']:.3g}")
        print(f"ended at: {end}")
    if args.plot:
        from shoal.equilibria.plot import plot_trajectory

        plot_trajectory(pr, traj, args.plot)
    return 0
