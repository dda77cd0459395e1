"""The two processes of the bare-floor fleet (`benchmarks.floor`): a world and N agents over
Shoal's Zenoh configuration, one msgpack message each way per vehicle and tick, one piqp
solve per agent step, nothing else (no recorder, supervisor, logging or validation).

    python -m benchmarks.floor_node world ENDPOINT N TICKS OUT.json
    python -m benchmarks.floor_node agent ENDPOINT ID
"""

from __future__ import annotations

import json
import queue
import sys
import threading
import time

import msgpack
import numpy as np
import piqp
import zenoh

from shoal.runtime.transport import ZenohOptions, zenoh_config

DT = 0.1  # s, the default scenario's control period


def _session(endpoint: str, listen: bool) -> zenoh.Session:
    opts = ZenohOptions(listen=[endpoint]) if listen else ZenohOptions(connect=[endpoint])
    return zenoh.open(zenoh_config(opts))


def _publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     express=True)


def _inbox_subscriber(session: zenoh.Session, key: str, inbox: queue.SimpleQueue) -> object:
    """The floor's receive path: the Zenoh thread hands the payload over, the main loop works."""
    return session.declare_subscriber(
        key, zenoh.handlers.Callback(lambda s: inbox.put(s.payload.to_bytes()), indirect=False))


def agent(endpoint: str, vid: int) -> None:
    session = _session(endpoint, listen=False)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    pub = _publisher(session, f"floor/cmd/{vid}")
    keep = [_inbox_subscriber(session, f"floor/state/{vid}", inbox),  # noqa: F841 (alive)
            session.liveliness().declare_token(f"floor/alive/{vid}")]
    P, c = np.diag([2.0, 2.0, 2.0]), np.zeros(3)
    G = np.array([[1.0, 0.5, -1.0], [-0.3, 1.0, 0.0], [0.2, -1.0, 0.0]])
    while True:  # until the benchmark kills it
        payload = inbox.get()
        msg = msgpack.unpackb(payload)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        h_u = np.array([-0.1 * msg["pose"][0], 1.0, 1.0])
        solver.setup(P=P, c=c, G=G, h_u=h_u, x_l=np.array([-1.0, -1.0, -np.inf]),
                     x_u=np.array([1.0, 1.0, np.inf]))
        solver.solve()
        x = solver.result.x
        pub.put(msgpack.packb({"id": vid, "tick": msg["tick"], "u": [float(x[0]), float(x[1])]}))


def world(endpoint: str, n: int, ticks: int, out: str) -> None:
    session = _session(endpoint, listen=True)
    alive: set[str] = set()
    cond = threading.Condition()

    def on_alive(sample: zenoh.Sample) -> None:
        with cond:
            alive.add(str(sample.key_expr))
            cond.notify_all()

    got: list[int] = []

    def on_cmd(sample: zenoh.Sample) -> None:
        with cond:
            got.append(msgpack.unpackb(sample.payload.to_bytes())["tick"])
            cond.notify_all()

    watch = session.liveliness().declare_subscriber(
        "floor/alive/*", zenoh.handlers.Callback(on_alive, indirect=False), history=True)
    sub = session.declare_subscriber("floor/cmd/*",
                                     zenoh.handlers.Callback(on_cmd, indirect=False))
    pubs = [_publisher(session, f"floor/state/{i}") for i in range(1, n + 1)]
    with cond:
        if not cond.wait_for(lambda: len(alive) >= n, 60.0):
            raise SystemExit("floor: agents never came up")
    x = np.zeros((n, 3))
    u = np.zeros((n, 2))
    timeouts = 0
    t0 = time.perf_counter()
    for k in range(ticks):
        with cond:
            got.clear()
        for i, pub in enumerate(pubs):
            pub.put(msgpack.packb({"id": i + 1, "tick": k, "t": k * DT,
                                   "pose": x[i].tolist(), "vel": u[i].tolist()}))
        with cond:
            if not cond.wait_for(lambda: len(got) >= n, 2.0):
                timeouts += 1
        x[:, 0] += DT * u[:, 0] * np.cos(x[:, 2])
        x[:, 1] += DT * u[:, 0] * np.sin(x[:, 2])
        x[:, 2] += DT * u[:, 1]
    wall = time.perf_counter() - t0
    del watch, sub
    with open(out, "w") as fh:
        json.dump({"vehicles": n, "ticks": ticks, "wall_s": wall, "timeouts": timeouts,
                   "speed_ratio": ticks * DT / wall}, fh)
    session.close()


def listener(endpoint: str, key_expr: str) -> None:
    """A passive subscriber (what a recorder or supervisor costs at the least)."""
    session = _session(endpoint, listen=False)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    keep = [_inbox_subscriber(session, key_expr, inbox)]  # noqa: F841 (alive)
    while True:
        msgpack.unpackb(inbox.get())


if __name__ == "__main__":
    role = sys.argv[1]
    if role == "agent":
        agent(sys.argv[2], int(sys.argv[3]))
    elif role == "listen":
        listener(sys.argv[2], sys.argv[3])
    else:
        world(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
