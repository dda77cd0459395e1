"""`shoal faults SCENARIO --runs N [--seed S] [--out DIR]`: a seeded fault campaign."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from shoal import scenario as scenario_mod
from shoal.errors import ShoalError
from shoal.fleet.campaign import TABLE_HEADER, fold, plan_run, run_result, table_row, totals_line
from shoal.fleet.launcher import Launcher, RunOptions


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("faults", help="run a seeded fault campaign",
                       description="Run N seeded fault runs (random kill/restart of one agent, a "
                                   "supervisor loss, 30% bursty loss on all links) and write "
                                   "DIR/campaign.json (docs/faults.md).")
    p.add_argument("scenario", type=Path)
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="DIR (default runs/faults-<name>)")
    p.add_argument("--duration", type=float, help="sim s per run (overrides run.duration)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.runs < 1:
        raise ShoalError("--runs: must be at least 1")
    sc = scenario_mod.load(args.scenario, args.sets)
    duration = float(args.duration or sc["run"]["duration"])
    out = args.out or Path("runs") / f"faults-{sc['name']}"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print(TABLE_HEADER, flush=True)
    for i in range(args.runs):
        seed = args.seed + i
        run_dir = out / f"run-{i:03d}"
        opts = RunOptions(scenario=args.scenario, sets=args.sets, duration=duration, seed=seed,
                          out=run_dir, quiet=True,
                          faults=plan_run(seed, scenario_mod.vehicle_ids(sc), duration))
        code, error = None, ""
        try:
            code = Launcher(opts).run()
        except ShoalError as exc:
            code, error = getattr(exc, "exit_code", 1), str(exc)
        if code == 130:  # interrupted (Ctrl-C or SIGTERM): the campaign stops here
            print(f"shoal faults: interrupted in run {i}; {out} holds the runs so far",
                  file=sys.stderr)
            return 130
        row = run_result(run_dir, code, error)
        row["deadlock"] = code == 0 and row["sim_time_s"] + 1e-6 < duration
        rows.append(row)
        print(table_row(i, seed, row), flush=True)
    result = fold(rows)
    (out / "campaign.json").write_text(json.dumps({**result, "per_run": rows}, indent=1))
    print(totals_line(result))
    print(f"campaign: {out / 'campaign.json'}")
    return 0
