"""Zenoh sessions from one factory with safe defaults, behind a small Bus interface.

Defaults (docs/protocol.md): peer mode, listen on tcp/127.0.0.1 only, multicast
scouting off, scouting delay 0, fast connect retry. Router endpoints (`--connect`) or client
mode only by explicit option. `MemoryBus` is the in-process twin for unit tests and batch runs.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

Callback = Callable[[str, bytes], None]

# One worker thread per Zenoh runtime pool (rx, tx, net, acc, app) instead of one per core: on
# 2 cores with a dozen fleet processes, fewer threads mean fewer wake-ups handed between them
# (measured: about 20 % less receive CPU per message, +8 % lockstep speed of the default
# scenario; docs/operations.md). Read by zenoh at its first session; the environment overrides.
os.environ.setdefault("ZENOH_RUNTIME", "(rx: (worker_threads: 1), tx: (worker_threads: 1), "
                      "net: (worker_threads: 1), acc: (worker_threads: 1), "
                      "app: (worker_threads: 1))")


@dataclass
class ZenohOptions:
    mode: str = "peer"  # peer | client | router
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)  # default: tcp/127.0.0.1:0 in peer/router
    user: str | None = None
    password: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # more config paths -> json values

    def as_args(self) -> list[str]:
        """The same options as command-line flags, to pass on to a child process."""
        args = ["--zenoh-mode", self.mode]
        for ep in self.connect:
            args += ["--connect", ep]
        for ep in self.listen:
            args += ["--listen", ep]
        if self.user:
            args += ["--zenoh-user", self.user]
        return args


def zenoh_config(opts: ZenohOptions) -> zenoh.Config:
    """A zenoh.Config with Shoal's safe defaults applied; never the library default."""
    if opts.mode not in ("peer", "client", "router"):
        raise ValueError(f"unknown zenoh mode {opts.mode!r}")
    conf = zenoh.Config()
    listen = opts.listen or (["tcp/127.0.0.1:0"] if opts.mode != "client" else [])
    settings: dict[str, Any] = {
        "mode": opts.mode,
        "scouting/multicast/enabled": False,
        "scouting/delay": 0,
        "listen/endpoints": listen,
        "connect/endpoints": opts.connect,
        "connect/timeout_ms": 10000 if opts.connect else -1,
        # a lost router (or router link) is retried every 250 ms at most: once it is back, a
        # client is on it again within 0.25 s, a small part of the 5 s an agent waits for the
        # world's token before it gives up (agents/process.py; docs/deployment.md)
        "connect/retry": {"period_init_ms": 50, "period_max_ms": 250,
                          "period_increase_factor": 2},
        # a silent peer is dropped after the lease: 5 s (keep-alive every 1.25 s) rides out a
        # CPU-starved 2-core machine running a 13-process fleet; the default is 10 s
        "transport/link/tx/lease": 5000,
        # a hung subscriber stalls a BLOCK publisher for this long (us), then its link closes;
        # the default 5 s would stall the whole lockstep fleet behind one frozen process
        "transport/link/tx/queue/congestion_control/block/wait_before_close": 200000,
        # shared memory between processes of one host, set here rather than inherited: puts of
        # 3 KB or more (large TickRecords) go through a 16 MiB /dev/shm pool, a one-time 17 MiB
        # of shared and 9 MiB of private memory in the world, recorder and supervisor
        # (docs/performance.md, Soak)
        "transport/shared_memory/enabled": True,
        "transport/shared_memory/transport_optimization/pool_size": 16 * 1024 * 1024,
        "transport/shared_memory/transport_optimization/message_size_threshold": 3072,
    }
    if opts.user is not None and opts.password is not None:
        settings["transport/auth/usrpwd/user"] = opts.user
        settings["transport/auth/usrpwd/password"] = opts.password
    settings.update(opts.extra)
    for path, value in settings.items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--zenoh-mode", default="peer", choices=("peer", "client", "router"),
                   help="session mode (default peer)")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (default tcp/127.0.0.1:0; repeatable)")
    g.add_argument("--zenoh-user", default=None, help="user name for Zenoh authentication")
    g.add_argument("--zenoh-password-file", default=None,
                   help="file holding the password for --zenoh-user")
    add_config_argument(g)


def add_config_argument(g: Any) -> None:
    g.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="JSON object of more Zenoh config paths and values applied over "
                        "Shoal's defaults, e.g. the transport/link/tls/... keys of a TLS "
                        "endpoint (docs/deployment.md); multicast scouting stays off")


def config_file_extra(path: str | None) -> dict[str, Any]:
    """The `--zenoh-config` file: {"transport/link/tls/root_ca_certificate": "ca.crt", ...}.
    ValueError on a file that is not such an object or turns multicast scouting on."""
    if not path:
        return {}
    try:
        extra = json.loads(open(path).read())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--zenoh-config {path}: {exc}") from None
    if not isinstance(extra, dict) or not all(isinstance(k, str) for k in extra):
        raise ValueError(f"--zenoh-config {path}: expected a JSON object of config paths")
    if extra.get("scouting/multicast/enabled") is True:
        raise ValueError(f"--zenoh-config {path}: multicast scouting stays off "
                         "(docs/protocol.md)")
    return extra


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    password = None
    if getattr(args, "zenoh_password_file", None):
        with open(args.zenoh_password_file) as fh:
            password = password_for(fh.read(), args.zenoh_user)
    return ZenohOptions(mode=args.zenoh_mode, connect=list(args.connect),
                        listen=list(args.listen), user=args.zenoh_user, password=password,
                        extra=config_file_extra(getattr(args, "zenoh_config", None)))


def password_for(text: str, user: str | None) -> str:
    """A password file holds the password, or `user:password` lines (a fleet credentials
    file, e.g. a compose secret): then the line of `user`."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) == 1 and ":" not in lines[0]:
        return lines[0]
    for ln in lines:
        name, sep, pw = ln.partition(":")
        if sep and name == user:
            return pw
    raise ValueError(f"no password for user {user!r} in the password file")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Bus(Protocol):
    def publish(self, key: str, payload: bytes) -> None: ...
    def declare(self, key: str) -> Any: ...
    def subscribe(self, key_expr: str, callback: Callback, remote_only: bool = False
                  ) -> Any: ...
    def token(self, key: str) -> Any: ...
    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> Any: ...
    def connected(self) -> bool: ...
    def close(self) -> None: ...


class ZenohBus:
    """Publish/subscribe/liveliness over one Zenoh session. Publishers are cached per key;
    `reliable_classes` keys (clock, cmd, state) use BLOCK congestion control."""

    def __init__(self, opts: ZenohOptions, block: Callable[[str], bool] | None = None) -> None:
        self.session = zenoh.open(zenoh_config(opts))
        self.mode = opts.mode
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._keep: list[Any] = []
        self._block = block or (lambda key: True)
        self._lock = threading.Lock()

    def publish(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self.declare(key)
        pub.put(payload)

    def declare(self, key: str) -> zenoh.Publisher:
        """The publisher of `key` (declared once). Declare a process's keys before the run:
        a first put through a new publisher was seen to reach its subscribers only after
        more than 0.5 s on a loaded machine (a lockstep wait timed out on it)."""
        with self._lock:
            pub = self._pubs.get(key)
            if pub is None:
                cc = (zenoh.CongestionControl.BLOCK if self._block(key)
                      else zenoh.CongestionControl.DROP)
                pub = self._pubs[key] = self.session.declare_publisher(
                    key, congestion_control=cc, express=True)
            return pub

    def subscribe(self, key_expr: str, callback: Callback, remote_only: bool = False) -> Any:
        """callback(key, payload) on Zenoh's network thread (`indirect=False`: no extra Python
        thread per subscription). It must return at once: hand the payload over, nothing else
        (zenoh-python: callbacks must neither block nor call Zenoh). `remote_only`: not this
        session's own puts (an agent's PathInfo wildcard would otherwise deliver its own
        PathInfo every tick, one decode in seven for a six-vehicle road)."""

        def _cb(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        origin = zenoh.Locality.REMOTE if remote_only else None
        sub = self.session.declare_subscriber(key_expr,
                                              zenoh.handlers.Callback(_cb, indirect=False),
                                              allowed_origin=origin)
        self._keep.append(sub)
        return sub

    def token(self, key: str) -> Any:
        tok = self.session.liveliness().declare_token(key)
        self._keep.append(tok)
        return tok

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> Any:
        """callback(key, alive) for tokens appearing (True) and vanishing (False), including
        tokens that existed before the call."""

        def _cb(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(
            key_expr, zenoh.handlers.Callback(_cb, indirect=False), history=True)
        self._keep.append(sub)
        return sub

    def connected(self) -> bool:
        """Whether this session can reach the fleet at all: a client only through a router
        (Zenoh lists none while it has lost its router); a peer or a router always.
        Main loop only: it calls Zenoh."""
        return self.mode != "client" or bool(list(self.session.info.routers_zid()))

    def close(self) -> None:
        for obj in self._keep:
            try:
                obj.undeclare()
            except Exception:  # already gone with the session
                pass
        self._keep.clear()
        self._pubs.clear()
        self.session.close()


def _matches(key_expr: str, key: str) -> bool:
    """Zenoh key-expression match for the subset Shoal uses (* and trailing **)."""
    ke, kk = key_expr.split("/"), key.split("/")
    for i, part in enumerate(ke):
        if part == "**":
            return True
        if i >= len(kk) or (part != "*" and part != kk[i]):
            return False
    return len(ke) == len(kk)


class MemoryBus:
    """In-process bus with the ZenohBus interface: synchronous delivery, for unit tests."""

    def __init__(self) -> None:
        self._subs: list[tuple[str, Callback]] = []
        self._alive_watch: list[tuple[str, Callable[[str, bool], None]]] = []
        self._tokens: set[str] = set()
        self.published: list[tuple[str, bytes]] = []

    def declare(self, key: str) -> Any:
        return key

    def publish(self, key: str, payload: bytes) -> None:
        self.published.append((key, payload))
        for expr, cb in list(self._subs):
            if _matches(expr, key):
                cb(key, payload)

    def subscribe(self, key_expr: str, callback: Callback, remote_only: bool = False) -> Any:
        # one bus for the whole test: there is no other session, `remote_only` changes nothing
        self._subs.append((key_expr, callback))
        return (key_expr, callback)

    def token(self, key: str) -> Any:
        self._tokens.add(key)
        for expr, cb in self._alive_watch:
            if _matches(expr, key):
                cb(key, True)
        return key

    def drop_token(self, key: str) -> None:
        self._tokens.discard(key)
        for expr, cb in self._alive_watch:
            if _matches(expr, key):
                cb(key, False)

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]) -> Any:
        self._alive_watch.append((key_expr, callback))
        for key in sorted(self._tokens):
            if _matches(key_expr, key):
                callback(key, True)
        return key_expr

    def connected(self) -> bool:
        return True

    def close(self) -> None:
        self._subs.clear()
