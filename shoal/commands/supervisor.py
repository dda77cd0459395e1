"""`shoal supervisor`: liveliness and the fleet's priority vector."""

from __future__ import annotations

import argparse

from shoal.commands._node import node_parser, run_node


def register(sub: argparse._SubParsersAction) -> None:
    p = node_parser(sub, "supervisor", "run the supervisor process (priorities)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from supervisor.process import main

    return run_node("supervisor", 0, args, main)
