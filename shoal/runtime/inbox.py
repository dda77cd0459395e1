"""The one timed take from a process's inbox (a `queue.SimpleQueue`).

Every main loop waits on its inbox with a timeout, and that wait must end when it says.
CPython 3.11's `SimpleQueue.get(timeout=t)` does not always: when it finds the queue empty and
its internal lock free (the state after a `put` woke an earlier `get`), it takes the lock
without waiting, recomputes the time left, and, if the deadline passed by 1 us or more in
between (the thread was preempted), waits on the lock with a negative timeout, which means
without end: until the next `put`. A world waiting 1.2 ms for the next realtime tick then
hangs for as long as nobody sends it anything, and nobody does (the vehicles wait for its
state). Measured here (docs/faults.md "Long runs"): 3 such hangs in 7,615 gets of 2 us,
and a 1 h soak whose world stopped at 2,079 s.

`get_nowait()` on an empty queue leaves that lock taken, so the timed `get` after it goes
straight to one wait of the full, positive timeout: the wait `take` does.
"""

from __future__ import annotations

import queue
from typing import Any


def take(inbox: queue.SimpleQueue, timeout: float) -> Any:
    """The next item of `inbox`, waiting at most `timeout` s (<= 0: not at all); raises
    `queue.Empty` when none came."""
    try:
        return inbox.get_nowait()
    except queue.Empty:
        if timeout <= 0:
            raise
    return inbox.get(timeout=timeout)
