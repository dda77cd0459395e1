"""`shoal report RUN_DIR`: one HTML page with a run's figures and its summary table."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("report", help="write RUN_DIR/report.html", description=__doc__)
    p.add_argument("run_dir", type=Path, help="run directory (holds run.mcap, summary.json)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shoal.results.report import write_report

    print(write_report(args.run_dir))
    return 0
