"""`shoal analyze PROBLEM.toml`: equilibria of a CLF-CBF QP design (thesis ch. 5)."""

from __future__ import annotations

import argparse
import json

from shoal.equilibria.analysis import analyse, analyse_cbf
from shoal.equilibria.compatibility import compatible_hessian
from shoal.equilibria.problem_file import load_problem
from shoal.equilibria.report import analysis_dict, analysis_text


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("analyze", help="find and classify the equilibria of a "
                              "CLF-CBF QP (docs/equilibria.md)")
    p.add_argument("problem", help="PROBLEM.toml")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="OUT.png", help="phase portrait and Q-function")
    p.add_argument("--compatibilize", action="store_true",
                   help="compute the compatible Hessian (5.130) per CBF and analyse it")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    pf = load_problem(args.problem)
    problem = pf.problem
    result = analyse(problem)
    compat = None
    if args.compatibilize:
        compat = []
        for i in range(len(problem.cbf_hessians)):
            ch = compatible_hessian(problem, i, pf.adaptive["safe_tol"])
            if not ch.compatible:
                result.warnings.append(f"cbf {i}: (5.130) found no compatible Hessian")
            compat.append((ch.H, analyse_cbf(problem, i, ch.H)))
    out = analysis_dict(result, compat)
    print(json.dumps(out, indent=2) if args.json else analysis_text(out))
    if args.plot:
        from shoal.equilibria.plot import plot_analysis

        plot_analysis(problem, result, args.plot)
    return 0
