"""The router process: a Zenoh router in Python (no zenohd needed), `shoal router`.

A second router connects to the first (`--connect`, authenticated with `--user` and
`--password-file` against the first's dictionary) and may pin its Zenoh id (`--id`) so the
other's access control can name it (docs/deployment.md). `--open-at T`: start up now, open
the session at wall-clock time T (UNIX s; the launcher's restart of a killed router: the
outage is its restart_after, not that plus the interpreter's start-up).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

from shoal.fleet.security import router_extra
from shoal.runtime.transport import (
    ZenohOptions,
    config_file_extra,
    password_for,
    zenoh_config,
)


def main(args: argparse.Namespace) -> int:
    """Open the router session from the parsed `shoal router` arguments; serve until SIGTERM
    or SIGINT."""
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
    if args.id:
        extra["id"] = args.id
    try:
        extra.update(config_file_extra(args.zenoh_config))
    except ValueError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    password = None
    if args.password_file:
        try:
            password = password_for(open(args.password_file).read(), args.user)
        except (OSError, ValueError) as exc:
            print(f"router: cannot read --password-file {args.password_file}: {exc}",
                  file=sys.stderr)
            return 2
    opts = ZenohOptions(mode="router", listen=args.listen or ["tcp/127.0.0.1:7447"],
                        connect=args.connect, user=args.user, password=password, extra=extra)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        conf = zenoh_config(opts)
    except Exception as exc:
        print(f"router: bad configuration: {exc}", file=sys.stderr, flush=True)
        return 2
    if stop.wait(max(0.0, args.open_at - time.time())):
        return 0
    try:
        session = zenoh.open(conf)
    except Exception as exc:
        print(f"router: cannot start: {exc}", file=sys.stderr, flush=True)
        return 1
    auth = "user/password authentication" if args.dictionary_file else "no authentication"
    if any(ep.startswith(("tls/", "quic/")) for ep in opts.listen):
        auth += ", TLS"
    print(f"router: listening on {', '.join(opts.listen)} ({auth}"
          f"{', access control' if acl else ''})", flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    sys.stdout.flush()
    os._exit(0)
