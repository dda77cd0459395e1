"""The world's exact safety check off its critical path, in a child process.

The exact check of every physics substep (`simworld.safety.SafetyMonitor`) costs about 2 ms
per substep on the six-vehicle, three-lane road. Inline, in `--mode realtime`, it made the world
start ticks late and the agents miss their deadlines; in lockstep it held up every tick
(docs/performance.md "The exact check in its own process"). Here it runs in a child process
that checks the same substeps in the same order, so its results are those of the inline check,
only later (`check_lag_max_s`). In realtime the child runs under SCHED_IDLE: it takes only the
CPU the fleet leaves, so it never delays a deadline; in lockstep at normal priority.

The world writes each tick's substeps as one length-prefixed pickle frame to a non-blocking
pipe from its main loop: no feeder thread, whose GIL hand-offs delayed the world's Clock
(measured: 41 late commands with a `multiprocessing.Queue` feeding a child that checked
nothing). What the pipe cannot take now waits in `pending` for the next tick.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import select
import signal
import struct
import time
from typing import Any

import numpy as np

PARENT_POLL_S = 1.0  # the child checks every second that the world still exists
FRAME = struct.Struct("<I")  # frame length prefix
Substep = tuple[float, np.ndarray, "np.ndarray | None", float]  # t, poses, obstacles, integrated


def _frames(fd: int) -> Any:
    """The frames the world writes, until it closes the pipe."""
    buf = bytearray()
    while chunk := os.read(fd, 1 << 16):
        buf += chunk
        at = 0
        while len(buf) - at >= FRAME.size:
            (size,) = FRAME.unpack_from(buf, at)
            if len(buf) - at < FRAME.size + size:
                break
            yield pickle.loads(buf[at + FRAME.size:at + FRAME.size + size])
            at += FRAME.size + size
        del buf[:at]


def _serve(reader: Any, result: Any, scenario: dict[str, Any], parent: int, idle: bool) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the world decides when the check ends
    if idle:  # only the CPU nobody else wants
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    from simworld.safety import SafetyMonitor

    monitor = SafetyMonitor(scenario)
    lag = 0.0
    fd = reader.fileno()
    while not select.select([fd], [], [], PARENT_POLL_S)[0]:
        if os.getppid() != parent:
            return  # the world died before its first tick
    for frame in _frames(fd):
        if frame is None:  # the end: every substep before it is checked
            result.send({**monitor.summary(), "check_lag_max_s": round(lag, 4)})
            return
        for t, poses, obstacle_poses, integrated in frame:
            monitor.check(t, poses, obstacle_poses)
            lag = max(lag, time.monotonic() - integrated)
    # EOF without the end: the world is gone, nobody reads a summary


class CheckWorker:
    """`SafetyMonitor.check` in a child process (SCHED_IDLE with `idle`). `check(substeps)`
    never blocks; `summary(timeout)` ends the child and returns the monitor's summary with
    `check_lag_max_s` (wall s from a substep's integration to the end of its check)."""

    def __init__(self, scenario: dict[str, Any], idle: bool) -> None:
        ctx = mp.get_context("spawn")  # no fork: the world's Zenoh threads are already running
        reader, self.writer = ctx.Pipe(duplex=False)
        self.result, child_end = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_serve, name="shoal-safety-check", daemon=True,
                                args=(reader, child_end, scenario, os.getpid(), idle))
        self.proc.start()
        reader.close()
        child_end.close()
        self.fd = self.writer.fileno()
        os.set_blocking(self.fd, False)
        self.pending = bytearray()

    def check(self, substeps: list[Substep] | None) -> None:
        """Queue one tick's substeps (None: the end) and write what the pipe takes now."""
        payload = pickle.dumps(substeps, protocol=pickle.HIGHEST_PROTOCOL)
        self.pending += FRAME.pack(len(payload)) + payload
        self.flush()

    def flush(self) -> None:
        try:
            while self.pending:
                n = os.write(self.fd, self.pending)
                del self.pending[:n]
        except BlockingIOError:
            pass  # the child is behind: the rest waits for the next tick
        except BrokenPipeError:
            self.pending.clear()  # the child died: summary() reports None

    def summary(self, timeout: float) -> dict[str, Any] | None:
        """The check's summary once the child has checked every substep; None if it did not
        finish within `timeout` wall seconds (or died): the caller counts that wait."""
        self.check(None)
        deadline = time.monotonic() + timeout
        while self.pending and self.proc.is_alive() and time.monotonic() < deadline:
            select.select([], [self.fd], [], 0.1)
            self.flush()
        out = None
        if self.result.poll(max(0.0, deadline - time.monotonic())):
            try:
                out = self.result.recv()
            except EOFError:  # the child died before its summary
                pass
        self.writer.close()
        self.proc.join(timeout=1.0)
        if self.proc.is_alive():
            self.proc.kill()
        return out
