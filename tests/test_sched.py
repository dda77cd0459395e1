"""Real-time scheduling of the world and the agents (shoal/runtime/sched.py). The policy is
only ever changed in child processes: the test process keeps its own scheduler."""

import os
import subprocess
import sys
import textwrap

import pytest
from fleet import fifo_allowed

from shoal import scenario as sc
from shoal.errors import ScenarioError
from shoal.runtime import sched


def scenario(mode: str, prio: object = None) -> dict:
    run = {"mode": mode, **({} if prio is None else {"realtime_priority": prio})}
    return sc.resolve({"run": run, "vehicles": [{"id": 1, "start": [0, 0]}]}, "t")


def test_only_the_world_and_the_agents_in_realtime_get_fifo_the_world_one_above():
    rt = scenario("realtime")
    assert sched.fifo_priority("agent", rt) == 10
    assert sched.fifo_priority("world", rt) == 11
    for role in ("recorder", "supervisor", "launcher", "bridge"):
        assert sched.fifo_priority(role, rt) is None
    assert sched.fifo_priority("world", scenario("lockstep")) is None
    assert sched.fifo_priority("agent", scenario("realtime", 0)) is None
    assert sched.fifo_priority("world", scenario("realtime", 40)) == 41


@pytest.mark.parametrize("bad", [-1, 99, 2.5, True, "10"])
def test_a_bad_realtime_priority_names_the_key(bad):
    with pytest.raises(ScenarioError, match="run.realtime_priority"):
        scenario("realtime", bad)


def test_a_refusal_leaves_every_thread_under_the_normal_scheduler_and_says_why(monkeypatch):
    calls = []

    def setscheduler(tid, policy, param):
        calls.append((tid, policy))
        if tid == 102 and policy == os.SCHED_FIFO:
            raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", setscheduler)
    monkeypatch.setattr(sched, "threads", lambda: [101, 102, 103])
    prio, note = sched.apply_realtime_scheduling("world", scenario("realtime"))
    assert prio is None
    assert "SCHED_FIFO 11 refused" in note and "Operation not permitted" in note
    # the thread already moved goes back; the one after the refusal is never touched
    assert calls == [(101, os.SCHED_FIFO), (102, os.SCHED_FIFO), (101, os.SCHED_OTHER)]
    calls.clear()
    assert sched.apply_realtime_scheduling("recorder", scenario("realtime")) == (None, "")
    assert calls == []


def test_python_m_shoal_runs_blas_on_one_thread():
    """numpy imported by `python -m shoal` (its __main__ sets the BLAS thread count first)
    starts no thread of its own: no OpenBLAS worker that a FIFO caller spin-waits for."""
    code = ("import runpy, sys, os; sys.argv = ['shoal', '--help']\n"
            "try:\n    runpy.run_module('shoal', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "import numpy; print(len(os.listdir('/proc/self/task')))")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=60)
    assert out.stdout.strip().split("\n")[-1] == "1", out.stderr


@pytest.mark.skipif(not fifo_allowed(), reason="this machine refuses SCHED_FIFO")
def test_every_thread_zenoh_started_runs_at_the_agents_fifo_priority():
    code = textwrap.dedent("""
        import os, sys
        from shoal import scenario as sc
        from shoal.runtime.sched import apply_realtime_scheduling
        from shoal.runtime.transport import ZenohBus, ZenohOptions
        s = sc.resolve({"run": {"mode": "realtime"},
                        "vehicles": [{"id": 1, "start": [0, 0]}]}, "t")
        bus = ZenohBus(ZenohOptions(mode="peer", listen=["tcp/127.0.0.1:0"]))
        print(apply_realtime_scheduling("agent", s)[0])
        for tid in sorted(os.listdir("/proc/self/task")):
            stat = open(f"/proc/self/task/{tid}/stat").read()
            comm, rest = stat[stat.index("(") + 1:stat.rindex(")")], stat[stat.rindex(")") + 2:]
            fields = rest.split()
            print(comm, fields[38], fields[37])  # proc(5): policy is field 41, rt_priority 40
        bus.close()
        sys.stdout.flush()
        os._exit(0)
    """)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env=env)
    lines = out.stdout.split("\n")
    assert lines[0] == "10", out.stderr
    threads = [ln.split() for ln in lines[1:] if ln]
    assert {t[0] for t in threads} >= {"python", "net-0", "acc-0"}  # main thread and Zenoh's
    assert all(t[1] == str(os.SCHED_FIFO) and t[2] == "10" for t in threads), threads
