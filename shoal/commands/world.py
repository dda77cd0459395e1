"""`shoal world`: the world process (true state, dynamics, clock)."""

from __future__ import annotations

import argparse

from shoal.commands._node import node_parser, run_node


def register(sub: argparse._SubParsersAction) -> None:
    p = node_parser(sub, "world", "run the world process (dynamics and the clock)")
    p.add_argument("--wait-for", action="append", default=[], metavar="ROLE/ID",
                   help="also wait for this liveliness token before tick 0, e.g. recorder/0")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from simworld.world import main

    return run_node("world", 0, args, lambda node: main(node, args.wait_for))
