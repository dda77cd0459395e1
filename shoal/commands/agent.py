"""`shoal agent --id N`: one vehicle's process (observers -> controller -> command)."""

from __future__ import annotations

import argparse

from shoal.commands._node import node_parser, run_node


def register(sub: argparse._SubParsersAction) -> None:
    p = node_parser(sub, "agent", "run one vehicle's process")
    p.add_argument("--id", type=int, required=True, help="vehicle id (from the scenario)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from agents.process import main

    return run_node("agent", args.id, args, lambda node: main(node, args.id))
