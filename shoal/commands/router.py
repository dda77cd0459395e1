"""`shoal router --listen tcp/127.0.0.1:7447`: a Zenoh router in Python (no zenohd needed)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

from shoal.fleet.security import router_extra
from shoal.runtime.transport import ZenohOptions, zenoh_config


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
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import zenoh

    acl = None
    if args.acl_file:
        try:
            acl = json.loads(open(args.acl_file).read())
        except (OSError, ValueError) as exc:
            print(f"router: cannot read --acl-file {args.acl_file}: {exc}", file=sys.stderr)
            return 2
    extra = router_extra(args.dictionary_file, acl) if args.dictionary_file else {}
    if acl is not None and not args.dictionary_file:
        extra = {"access_control": acl}
    opts = ZenohOptions(mode="router", listen=args.listen or ["tcp/127.0.0.1:7447"],
                        connect=args.connect, extra=extra)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(zenoh_config(opts))
    except Exception as exc:
        print(f"router: cannot start: {exc}", file=sys.stderr, flush=True)
        return 1
    auth = "user/password authentication" if args.dictionary_file else "no authentication"
    print(f"router: listening on {', '.join(opts.listen)} ({auth}"
          f"{', access control' if acl else ''})", flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    sys.stdout.flush()
    os._exit(0)
