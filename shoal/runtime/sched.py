"""Real-time scheduling of the processes on a tick's critical path (docs/performance.md,
"Real-time scheduling").

In `--mode realtime` the world and the agents decide every deadline: a Clock goes out, each
agent steps and answers, the world applies the Commands that came within the period. Under the
normal scheduler (CFS) the recorder, the supervisor, the launcher and any other work on the
machine share the cores with them at equal weight, so a tick on which one of those runs ends
late. Here the world and the agents ask for SCHED_FIFO (POSIX real-time, sched(7)): a runnable
FIFO thread always runs before every normal one. The world gets one level above the agents, so
its Clock and its intake of Commands never wait behind a step.

The policy is set when the process enters its main loop (after its start-up: imports, the
controller's warm-up, the waits for the recorder and the peers run under the normal scheduler,
so fifty starting agents do not starve the recorder's start-up), on every thread the process
has then: its main thread and the threads Zenoh started (its network, receive and transmit
threads), so a Command that arrives wakes the world's receive thread at FIFO too. Threads
started later inherit it from the thread that starts them. A FIFO thread must never wait,
spinning, for a thread under the normal scheduler, which on a busy machine may never run
again: OpenBLAS's worker threads (started at numpy's import, spin-waited for by their caller)
made cmpf_auv_50 hang in realtime with two agents' main threads at 100 % of both cores when only
the main thread was FIFO. Now every thread is, and `python -m shoal` runs BLAS on one thread
anyway (shoal/__main__.py; small matrices gain nothing from more). The world's exact-check
process is started before, under the normal scheduler, and lowers itself to SCHED_IDLE
(simworld/check_worker.py).

Linux bounds FIFO work at `sched_rt_runtime_us` of every `sched_rt_period_us` (950 ms of 1 s
by default): a fleet that overloads the machine is throttled, not left to starve it. A process
that may not use SCHED_FIFO (no CAP_SYS_NICE, no real-time budget in its cgroup) runs under the
normal scheduler and says so (`deadline.fifo_priority` in summary.json is null for it).
"""

from __future__ import annotations

import os
from typing import Any

from shoal.defaults import setting

# The level above the agents' `run.realtime_priority` that the world takes.
ROLE_LEVEL = {"world": 1, "agent": 0}


def fifo_priority(role: str, scenario: dict[str, Any]) -> int | None:
    """The SCHED_FIFO priority this process should run at (None: the normal scheduler): only
    the world and the agents, only in realtime, only with `run.realtime_priority` > 0."""
    base = int(setting(scenario, "run.realtime_priority"))
    if setting(scenario, "run.mode") != "realtime" or base <= 0 or role not in ROLE_LEVEL:
        return None
    return base + ROLE_LEVEL[role]


def threads() -> list[int]:
    """The thread ids of this process now (Linux /proc; [0], the caller, where unreadable)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def apply_realtime_scheduling(role: str, scenario: dict[str, Any]) -> tuple[int | None, str]:
    """Put every thread of this process (and so the threads they start from now on) under
    SCHED_FIFO at `fifo_priority`. Returns (the priority applied or None, a note: '' when
    nothing was asked or it was applied, else why it was refused). Refused for one thread,
    the threads already moved go back to the normal scheduler: all or none."""
    prio = fifo_priority(role, scenario)
    if prio is None:
        return None, ""
    moved: list[int] = []
    for tid in threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(prio))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as exc:
            for t in moved:
                try:
                    os.sched_setscheduler(t, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
            return None, f"SCHED_FIFO {prio} refused ({exc.strerror or exc}): normal scheduler"
        moved.append(tid)
    return prio, ""
