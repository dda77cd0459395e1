"""`shoal router --listen tcp/127.0.0.1:7447`: a Zenoh router in Python (no zenohd needed)."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from shoal.transport import ZenohOptions, zenoh_config


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a Zenoh router for client processes",
                       description="run a Zenoh router (router mode session) until SIGTERM")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (default tcp/127.0.0.1:7447)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="other routers to connect to")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import zenoh

    opts = ZenohOptions(mode="router", listen=args.listen or ["tcp/127.0.0.1:7447"],
                        connect=args.connect)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(zenoh_config(opts))
    except Exception as exc:
        print(f"router: cannot start: {exc}", file=sys.stderr, flush=True)
        return 1
    print(f"router: listening on {', '.join(opts.listen)}", flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    sys.stdout.flush()
    os._exit(0)
