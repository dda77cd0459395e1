"""`shoal router --listen tcp/127.0.0.1:7447`: the router process (shoal/router/)."""

from __future__ import annotations

import argparse

from shoal.runtime.transport import add_config_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a Zenoh router for client processes",
                       description="run a Zenoh router (router mode session) until SIGTERM")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (default tcp/127.0.0.1:7447)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="other routers to connect to")
    p.add_argument("--dictionary-file", metavar="FILE",
                   help="user:password lines: authenticate every session (Zenoh usrpwd)")
    p.add_argument("--acl-file", metavar="FILE",
                   help="JSON Zenoh access_control table (shoal run --router writes one)")
    p.add_argument("--id", metavar="HEX", help="this router's Zenoh id (up to 32 hex digits)")
    p.add_argument("--user", help="user name to authenticate with at the routers it connects to")
    p.add_argument("--password-file", metavar="FILE", help="the password of --user")
    add_config_argument(p)
    p.add_argument("--open-at", type=float, default=0.0, metavar="T",
                   help="open the session at wall-clock time T (UNIX seconds; default now)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from shoal.router.process import main

    return main(args)
