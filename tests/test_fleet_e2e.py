"""The default scenario end to end: separate OS processes over real Zenoh, in lockstep."""

import json
import os
import signal
import subprocess

import numpy as np
import pytest
from fleet import (
    SCENARIOS,
    fifo_allowed,
    fleet_session,
    run_fleet,
    run_info,
    start_fleet,
    wait_for,
)
from mcap.reader import make_reader

from proto import Clock, Command, DecodeError, decode

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("default") / "run"
    run = run_fleet(out, "--duration", "60", "--seed", "3")
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def test_fleet_runs_as_separate_processes(default_run):
    s = default_run.summary
    pids = {p["pid"] for p in s["processes"]}
    assert len(pids) >= 6 and os.getpid() not in pids
    assert {p["role"] for p in s["processes"]} >= {"world", "supervisor", "recorder", "agent"}
    assert all(p["exit_code"] == 0 for p in s["processes"])
    assert s["sim_time_s"] == pytest.approx(60.0)
    assert s["mode"] == "lockstep" and s["seed"] == 3 and s["speed_ratio"] > 1


def test_every_vehicle_converges_to_its_path(default_run):
    vehicles = default_run.summary["vehicles"]
    assert [v["id"] for v in vehicles] == [1, 2, 3]
    for v in vehicles:
        assert v["path_error_max"] > 1.0  # they start off the path ...
        assert v["path_error_steady_mean"] < 0.2  # ... and converge
        assert v["path_error_final"] < 0.2


def test_summary_counts_messages_and_qps(default_run):
    s = default_run.summary
    m = s["messages"]
    ticks = 600
    assert m["by_class"]["published"]["cmd"] == 3 * (ticks + 1)
    assert m["by_class"]["received"]["clock"] >= 3 * (ticks + 1)  # every agent, every tick
    assert m["by_class"]["received"]["cmd"] >= 2 * 3 * (ticks + 1)  # world and supervisor
    assert m["malformed_dropped"] == 0
    assert s["qp"] == {"solves": 0, "infeasible": 0, "fallbacks": 0, "p50_us": 0.0,
                       "p99_us": 0.0}
    assert s["min_separation_m"] > 0


def test_recording_has_every_vehicle_channel(default_run):
    with open(default_run.run_dir / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts
        schemas = {s.id: s.name for s in summary.schemas.values()}
        clocks = [decode(m.data, Clock) for _, c, m in
                  reader.iter_messages(topics=["shoal/" + _run_id(default_run) + "/clock"])]
        cmds = [decode(m.data, Command) for _, c, m in
                reader.iter_messages(topics=["shoal/" + _run_id(default_run) +
                                             "/vehicle/1/cmd"])]
    states = [st for c in clocks for st in c.states if st.id == 1]
    run = _run_id(default_run)
    for vid in (1, 2, 3):
        for kind in ("cmd", "path"):
            key = f"shoal/{run}/vehicle/{vid}/{kind}"
            assert key in topics and counts[topics[key].id] > 0, key
        pose = topics[f"/vehicle/{vid}/pose"]
        assert schemas[pose.schema_id] == "foxglove.PoseInFrame"
    assert len(states) == 601 and states[-1].t == pytest.approx(60.0)
    assert all(c.diag is not None and c.diag.tick == c.tick for c in cmds)  # diagnostics ride along
    assert (default_run.run_dir / "scenario.toml").exists()


def _run_id(run):
    return run_info(run.run_dir)["run_id"]


def test_garbage_on_cmd_and_path_keys_is_dropped_and_counted(tmp_path):
    out = tmp_path / "run"
    # cooperative MPF: every agent listens to every neighbour's path key
    proc = start_fleet(out, str(SCENARIOS / "cmpf_auv.toml"), "--duration", "200", "--set",
                       "network.path_rate=2.0")
    info = run_info(out)
    bus = fleet_session(info, [1, 2, 3])
    ticks = []
    bus.subscribe(f"shoal/{info['run_id']}/clock", lambda k, p: ticks.append(p))
    try:
        wait_for(lambda: ticks, "the fleet's clock")
        garbage = [b"\xff\x00junk", b"\x93\x01\x02", b'{"json": 1}', b"\xc1" * 10]
        for i in range(40):
            for key in ("vehicle/1/cmd", "vehicle/2/path"):
                bus.publish(f"shoal/{info['run_id']}/{key}", garbage[i % len(garbage)])
        # the session stays open until the run ends: closing it at once discarded messages
        # still in its transmit queue
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        bus.close()
    assert proc.returncode == 0, stderr
    import json

    s = json.loads((out / "summary.json").read_text())
    dropped = s["messages"]["by_class"]["malformed_dropped"]
    assert dropped["cmd"] == 40  # the world subscribes to commands (and forwards valid ones)
    assert dropped["path"] == 3 * 40  # every agent hears vehicle 2's path key
    assert s["messages"]["malformed_dropped"] == dropped["cmd"] + dropped["path"]
    assert s["failsafe"]["events"] == 0  # the valid traffic went on: every command in time
    log = (out / "logs" / "world.log").read_text()
    assert 1 <= log.count("dropped malformed") < 40  # rate-limited: once per key per second


def test_a_crashed_agent_stops_the_run_with_its_name(tmp_path):
    out = tmp_path / "run"
    proc = start_fleet(out, "--duration", "100000")
    info = run_info(out)
    assert info["run_id"]

    pid = wait_for(lambda: _pid_of(out, "agent", 2), "agent 2 to start")
    ticks = []
    from shoal.runtime.transport import ZenohBus, ZenohOptions

    bus = ZenohBus(ZenohOptions(connect=[info["endpoint"]]))
    bus.subscribe(f"shoal/{info['run_id']}/clock", lambda k, p: ticks.append(p))
    wait_for(lambda: len(ticks) > 10, "the run to be under way")
    bus.close()
    os.kill(pid, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "agent-2" in stderr and f"pid {pid}" in stderr and "Traceback" not in stderr
    import json

    s = json.loads((out / "summary.json").read_text())
    assert {p["role"]: p for p in s["processes"] if p["id"] == 2}["agent"]["exit_code"] == -9
    assert all(p["exit_code"] is not None for p in s["processes"])  # no orphans left running


def _pid_of(run_dir, role, ident):
    import json

    try:
        procs = json.loads((run_dir / "processes.json").read_text())
    except (OSError, ValueError):
        return 0
    return next((p["pid"] for p in procs if p["role"] == role and p["id"] == ident), 0)


def test_router_topology_runs_the_default_scenario(tmp_path):
    run = run_fleet(tmp_path / "run", "--router", "--duration", "30")
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    assert "router" in {p["role"] for p in s["processes"]}
    assert s["sim_time_s"] == pytest.approx(30.0)
    assert s["messages"]["by_class"]["published"]["cmd"] == 3 * 301


def test_realtime_mode_follows_the_wall_clock(tmp_path):
    run = run_fleet(tmp_path / "run", "--mode", "realtime", "--duration", "3")
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    assert s["mode"] == "realtime"
    assert s["speed_ratio"] == pytest.approx(1.0, abs=0.1)
    assert s["wall_time_s"] >= 3.0
    # the world one above the agents under SCHED_FIFO, where this machine allows it
    allowed = fifo_allowed()
    assert s["deadline"]["fifo_priority"] == {
        "world": 11 if allowed else None,
        **{f"agent-{i}": 10 if allowed else None for i in (1, 2, 3)}}


def test_lockstep_keeps_the_normal_scheduler(default_run):
    assert set(default_run.summary["deadline"]["fifo_priority"].values()) == {None}


def test_commands_answer_every_tick_in_lockstep(default_run):
    with open(default_run.run_dir / "run.mcap", "rb") as fh:
        run = _run_id(default_run)
        ticks = [decode(m.data, Command).tick for _, _, m in
                 make_reader(fh).iter_messages(topics=[f"shoal/{run}/vehicle/2/cmd"])]
    assert sorted(ticks) == list(range(601))
    assert np.all(np.diff(sorted(ticks)) == 1)


def test_decode_error_is_what_garbage_raises():
    with pytest.raises(DecodeError):
        decode(b"\xff\x00junk")


def under_way(out, ticks: int) -> list[int]:
    """Wait until the fleet in `out` has ticked `ticks` times; the pids of its processes."""
    from shoal.runtime.transport import ZenohBus, ZenohOptions

    info = run_info(out)
    seen = []
    bus = ZenohBus(ZenohOptions(connect=[info["endpoint"]]))
    bus.subscribe(f"shoal/{info['run_id']}/clock", lambda k, p: seen.append(p))
    wait_for(lambda: len(seen) > ticks, "the run to be under way")
    bus.close()
    return [p["pid"] for p in json.loads((out / "processes.json").read_text())]


@pytest.mark.parametrize("sig,times,ignored", [(signal.SIGINT, 1, False),
                                               (signal.SIGTERM, 1, False),
                                               (signal.SIGINT, 3, False),
                                               (signal.SIGINT, 1, True)],
                         ids=["ctrl-c", "sigterm", "ctrl-c-thrice", "ctrl-c-background-job"])
def test_ctrl_c_stops_every_process_and_keeps_the_recording(tmp_path, sig, times, ignored):
    import json

    out = tmp_path / "run"
    proc = start_fleet(out, "--duration", "100000", sigint_ignored=ignored)
    pids = under_way(out, 20)
    for _ in range(times):  # an impatient user: the next ones land during the cleanup
        proc.send_signal(sig)
        try:
            proc.wait(0.05)
        except subprocess.TimeoutExpired:
            pass
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in stderr and "Traceback" not in stderr
    for pid in pids:  # no orphans
        assert not os.path.exists(f"/proc/{pid}") or \
            open(f"/proc/{pid}/stat").read().split()[2] == "Z"
    s = json.loads((out / "summary.json").read_text())
    assert 0 < s["sim_time_s"] < 100000
    with open(out / "run.mcap", "rb") as fh:  # closed cleanly: the summary section is there
        assert make_reader(fh).get_summary().statistics.message_count > 0


def test_same_seed_gives_the_same_run_through_real_processes(tmp_path):
    """Lockstep + seeded link models: two runs of CMPF under bursty loss are identical."""
    args = (str(SCENARIOS / "cmpf_auv.toml"), "--duration", "25", "--seed", "5", "--set",
            'network.loss={model="gilbert_elliott", rate=0.3, burst=3}')
    runs = [run_fleet(tmp_path / f"r{i}", *args) for i in (1, 2)]
    for r in runs:
        assert r.proc.returncode == 0, r.proc.stderr
    for vid in (1, 2, 3):
        a, b = (np.load(r.run_dir / "series" / f"agent-{vid}.npz") for r in runs)
        assert len(a["t"]) == 251
        assert np.array_equal(a["u"], b["u"]) and np.array_equal(a["gamma"], b["gamma"])
    for r in runs:  # the loss was real (counters of the final tick's messages may differ:
        # whether they arrive before the world ends the run is not part of the run)
        assert sum(link["dropped"] for link in r.summary["links"].values()) > 0


def test_a_fleet_whose_launcher_died_is_reaped(tmp_path):
    """The suite's safety net (tests/conftest.py): a launcher killed outright leaves its
    processes running (each in its own session); `reap` finds and stops them by RUN_DIR."""
    from fleet import reap

    out = tmp_path / "run"
    proc = start_fleet(out, "--duration", "100000")
    pids = under_way(out, 5)
    proc.kill()
    proc.communicate()
    orphans = reap(proc, out)
    assert set(orphans) >= set(pids)  # world, recorder, supervisor, agents: all were left
    for pid in pids:
        wait_for(lambda pid=pid: not os.path.exists(f"/proc/{pid}") or
                 open(f"/proc/{pid}/stat").read().split()[2] == "Z", f"pid {pid} to go")
