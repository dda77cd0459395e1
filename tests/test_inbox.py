"""A main loop's timed wait on its inbox ends (shoal/runtime/inbox.py): the CPython 3.11
`SimpleQueue.get(timeout)` path that can wait without end is never taken."""

from __future__ import annotations

import queue
import threading
import time

import pytest

from shoal.runtime.inbox import take

HUNG_S = 1.0  # a wait of 2 us that lasts this long is a hang, not a slow machine


def test_take_with_a_tiny_timeout_never_hangs() -> None:
    # the state the 3.11 bug needs, made on every round: a put that woke the lock, the item
    # taken, the queue empty again, then a timed take whose deadline passes at once
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    started = [None]
    hangs = []
    stop = threading.Event()

    def watchdog() -> None:  # wakes (and counts) a take blocked far beyond its timeout
        while not stop.wait(0.1):
            t0 = started[0]
            if t0 is not None and time.monotonic() - t0 > HUNG_S:
                hangs.append(time.monotonic() - t0)
                inbox.put("wake")

    guard = threading.Thread(target=watchdog, daemon=True)
    guard.start()
    try:
        for _ in range(20_000):
            inbox.put(1)
            assert take(inbox, 1.0) == 1
            started[0] = time.monotonic()
            try:
                item = take(inbox, 2e-6)  # "wake": the watchdog ended a hang
            except queue.Empty:
                item = None
            started[0] = None
            if item is not None:
                break
    finally:
        stop.set()
        guard.join()
    assert hangs == []


def test_take_returns_what_another_thread_puts_and_zero_does_not_wait() -> None:
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    with pytest.raises(queue.Empty):
        take(inbox, 0.0)
    timer = threading.Timer(0.05, inbox.put, ("state",))
    timer.start()
    assert take(inbox, 30.0) == "state"
    timer.join()
