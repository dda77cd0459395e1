"""The live Foxglove bridge, seen by a real WebSocket client speaking the SDK's protocol
(tests/foxglove_client.py). First the bridge alone on an in-process bus (what a viewer receives
for each fleet message, pause and resume from the app), then through a real fleet (e2e):
`shoal run --foxglove`, then `shoal bridge foxglove --run-dir` attached once the first bridge is
killed; viewers that are killed and ones that never read; the fleet unaffected."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess

import pytest
from fleet import ROOT, SCENARIOS, run_info, shoal_cmd, start_fleet
from foxglove_client import FoxgloveClient, SlowClient
from synthetic_run import SCENARIO

from proto import (
    Clock,
    Command,
    Diagnostics,
    Event,
    FleetControl,
    Keys,
    PathInfo,
    TickRecord,
    VehicleState,
    decode,
    encode,
)
from shoal.cli import main
from shoal.errors import ShoalError
from shoal.foxglove.live import MAX_BEHIND, LiveFoxglove
from shoal.mavlink.geo import Origin, geodetic_from_local
from shoal.results.recording import load_recording
from shoal.runtime.attach import attach
from shoal.runtime.transport import MemoryBus, free_port
from shoal.scenario import load

RUN = "live"


def record(tick: int, paused: bool = False) -> bytes:
    """The world's TickRecord of `tick` (dt 0.1 s): the Clock with three vehicles' states (none
    when paused) and vehicle 1's Command with its Diagnostics and PathInfo."""
    keys, t = Keys(RUN), tick / 10
    states = [] if paused else [
        VehicleState(id=v, tick=tick, t=t, pose=[float(v), 2.0 * v, 0.0], vel=[1.0, 0.0])
        for v in (1, 2, 3)]
    items = [(keys.clock, encode(Clock(tick=tick, t=t, dt=0.1, paused=paused, states=states)))]
    if not paused:
        items.append((keys.cmd(1), encode(Command(
            id=1, tick=tick, u=[1.0, 0.0],
            diag=Diagnostics(id=1, tick=tick, t=t, values={"path_error": 0.5}),
            path=PathInfo(id=1, t=t, gamma=t, gamma_dot=1.0, pose=[1.0, 2.0, 0.0],
                          u=[1.0, 0.0])))))
    return encode(TickRecord(tick=tick, t=t, keys=[k for k, _ in items],
                             payloads=[p for _, p in items]))


@pytest.fixture
def live(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO)
    bus = MemoryBus()
    bridge = LiveFoxglove(bus, RUN, load(tmp_path / "s.toml"), Origin(38.7, -9.1), port=0)
    bridge.start()
    client = FoxgloveClient(bridge.port)
    yield bus, bridge, client
    client.close()
    bridge.close()


def drain_until(bridge: LiveFoxglove, predicate, what: str, timeout: float = 10.0) -> None:
    """Run the bridge's main loop until `predicate` (the SDK's callbacks hand over to it)."""
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        bridge.drain(0.05)


def test_a_viewer_gets_the_recordings_channels_in_sim_time(live):
    bus, bridge, client = live
    bus.publish(Keys(RUN).record, record(0))
    bridge.drain()
    topics = {"/tf", "/vehicle/1/fix", "/vehicle/1/pose", "/scene/vehicle/1", "/scene/map",
              "/vehicle/1/diagnostics"}
    client.wait(lambda: topics <= set(client.channels), "the channels advertised")
    drain_until(bridge, lambda: topics <= bridge.subscribed, "the viewer's subscriptions")
    for tick in range(1, 11):
        bus.publish(Keys(RUN).record, record(tick))
    bridge.drain()
    client.wait(lambda: client.count("/vehicle/1/fix") >= 2 and client.times[-1:] == [10**9],
                "fixes and the server time of tick 10")

    schema = {t: client.channels[t]["schemaName"] for t in topics}
    assert schema["/tf"] == "foxglove.FrameTransforms"
    assert schema["/vehicle/1/fix"] == "foxglove.LocationFix"
    assert client.channels["/vehicle/1/fix"]["encoding"] == "json"
    log_time, fix = client.messages["/vehicle/1/fix"][-1]
    assert log_time == 1_000_000_000  # sim time of tick 10, ns: not the wall clock
    assert fix["timestamp"] == {"sec": 1, "nsec": 0}
    assert fix["frame_id"] == "vehicle/1" and fix["heading"] == pytest.approx(math.pi / 2)
    assert (fix["latitude"], fix["longitude"]) == pytest.approx(
        geodetic_from_local(1.0, 2.0, Origin(38.7, -9.1)))  # the bridge's origin
    tf_times = [t for t, _ in client.messages["/tf"]]
    assert tf_times == sorted(tf_times) and tf_times[-1] == 1_000_000_000
    [frames] = [m["transforms"] for t, m in client.messages["/tf"] if t == 10**9]
    assert [f["child_frame_id"] for f in frames] == ["vehicle/1", "vehicle/2", "vehicle/3"]
    assert client.messages["/vehicle/1/diagnostics"][0][1]["values"] == {"path_error": 0.5}
    assert client.times == sorted(client.times)  # the app's clock follows sim time
    assert client.messages["/scene/map"]  # sent when the viewer subscribed, not 10 s later


def test_pause_and_resume_from_the_app_become_fleet_controls(live):
    bus, bridge, client = live
    controls: list[FleetControl] = []
    bus.subscribe(Keys(RUN).control, lambda k, p: controls.append(decode(p, FleetControl)))
    assert client.call("pause") == {"success": True, "message": "pause requested"}
    drain_until(bridge, lambda: len(controls) == 1, "the pause request")
    assert (controls[0].action, controls[0].source) == ("pause", "foxglove")
    events = [decode(p) for k, p in bus.published if k == Keys(RUN).events]
    assert isinstance(events[0], Event) and "Foxglove" in events[0].text

    bus.publish(Keys(RUN).record, record(5, paused=True))  # the world holds: paused Clock
    bridge.drain()
    client.wait(lambda: client.paused_values()[-1:] == [True], "paused = true in the app")
    client.set_parameter("paused", False)
    drain_until(bridge, lambda: len(controls) == 2, "the resume request")
    assert controls[1].action == "resume"
    bus.publish(Keys(RUN).record, record(6))
    bridge.drain()
    client.wait(lambda: client.paused_values()[-1:] == [False], "paused = false in the app")


def test_malformed_fleet_messages_are_counted_not_fatal(live):
    bus, bridge, client = live
    bus.publish(Keys(RUN).record, b"\x00not msgpack")
    bus.publish(Keys(RUN).events, b"\xc1")
    bus.publish(Keys(RUN).record, record(1))
    bridge.drain()
    assert bridge.counts["malformed"] == 2 and bridge.counts["ticks"] == 1
    client.wait(lambda: "/tf" in client.channels, "the channels of the good record")


def test_a_bridge_that_fell_behind_shows_the_newest_ticks(live):
    bus, bridge, client = live
    drain_until(bridge, lambda: "/events" in bridge.subscribed, "the viewer's subscriptions")
    for tick in range(MAX_BEHIND + 30):
        bus.publish(Keys(RUN).record, record(tick))
    bus.publish(Keys(RUN).events, encode(Event(t=0.5, level="info", source="t", text="kept")))
    bridge.drain()
    assert (bridge.counts["ticks"], bridge.counts["skipped"]) == (MAX_BEHIND, 30)
    client.wait(lambda: client.times[-1:] == [(MAX_BEHIND + 29) * 10**8], "the newest tick")
    assert client.times[0] == 30 * 10**8  # the oldest shown is the 30th: older ones skipped
    client.wait(lambda: client.count("/events"), "the event (events are never skipped)")


def test_bridge_foxglove_errors_are_one_line(tmp_path, capsys):
    assert main(["bridge", "foxglove", "--run-dir", str(tmp_path)]) == 1
    assert capsys.readouterr().err.strip() == (
        f"shoal bridge: {tmp_path / 'run.json'}: no such file (is a fleet running in "
        f"{tmp_path}? `shoal run` writes it once the fleet listens)")
    (tmp_path / "s.toml").write_text(SCENARIO)
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    (tmp_path / "run.json").write_text(json.dumps({"run_id": "x", "mode": "peer",
                                                   "endpoint": f"tcp/127.0.0.1:{free_port()}"}))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["bridge", "foxglove", "--run-dir", str(tmp_path), "--port", str(port)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"shoal bridge: --port {port}: cannot serve:") and "\n" not in err
    assert main(["run", str(tmp_path / "s.toml"), "--origin", "95,0"]) == 1
    assert "latitude in [-89, 89]" in capsys.readouterr().err


def test_attach_reads_the_run_endpoint_and_the_bridge_credentials(tmp_path):
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    (tmp_path / "run.json").write_text(json.dumps({
        "run_id": "r-1", "endpoint": "tcp/127.0.0.1:7447", "mode": "client", "auth": True}))
    with pytest.raises(ShoalError, match="no 'bridge' credentials"):
        attach(tmp_path, "bridge")
    (tmp_path / "credentials").mkdir()
    (tmp_path / "credentials" / "bridge.password").write_text("s3cret\n")
    found = attach(tmp_path, "bridge")
    assert (found.run_id, found.scenario) == ("r-1", tmp_path / "scenario.toml")
    opts = found.options
    assert (opts.mode, opts.connect, opts.user, opts.password) == (
        "client", ["tcp/127.0.0.1:7447"], "bridge", "s3cret")


# --- through a real fleet --------------------------------------------------------------------
DURATION = 40.0  # sim s, lockstep: a few wall seconds, held by the pause meanwhile


def two_vehicles(tmp) -> str:
    """default.toml without its third vehicle: world, recorder, supervisor, 2 agents and one
    bridge at a time stay within the 6 processes a test may start on this shared machine."""
    text = (SCENARIOS / "default.toml").read_text()
    path = tmp / "two.toml"
    path.write_text(text[:text.index("[[vehicles]]\nid = 3")])
    return str(path)


@pytest.fixture(scope="module")
def watched_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("foxglove")
    out = tmp / "run"
    port, port2 = free_port(), free_port()
    fleet = start_fleet(out, two_vehicles(tmp), "--foxglove", str(port),
                        "--duration", str(DURATION), "--origin", "38.7,-9.1")
    facts: dict = {"out": out}
    attached = None
    try:
        viewer = FoxgloveClient(port, timeout=60)
        slow = SlowClient(port, {"/tf"}, timeout=60)
        viewer.wait(lambda: viewer.count("/vehicle/2/fix") >= 2, "fixes of vehicle 2", 60)
        assert viewer.call("pause")["success"]
        viewer.wait(lambda: viewer.paused_values()[-1:] == [True], "the fleet paused", 30)
        facts["t_pause"] = viewer.times[-1]
        n_tf, n_times = viewer.count("/tf"), len(viewer.times)
        viewer.wait(lambda: len(viewer.times) >= n_times + 2, "paused Clocks", 30)
        facts["held_times"] = viewer.times[n_times:]
        facts["tf_while_paused"] = viewer.count("/tf") - n_tf
        facts["viewer"] = {t: list(m) for t, m in viewer.messages.items()}
        facts["channels"] = dict(viewer.channels)
        viewer.kill()  # a viewer that dies, then its bridge: the fleet (paused) waits for us
        slow.close()
        procs = json.loads((out / "processes.json").read_text())
        os.kill(next(p["pid"] for p in procs if p["role"] == "foxglove"), signal.SIGKILL)

        # a new bridge attaches to the running fleet from RUN_DIR and resumes it
        facts["run_id"] = run_info(out)["run_id"]
        attached = subprocess.Popen(
            shoal_cmd("bridge", "foxglove", "--run-dir", str(out), "--port", str(port2)),
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        second = FoxgloveClient(port2, timeout=60)
        slow2 = SlowClient(port2, {"/tf"}, timeout=60)
        second.wait(lambda: second.paused_values()[-1:] == [True], "paused, from the Clock", 30)
        second.set_parameter("paused", False)
        second.wait(lambda: second.count("/vehicle/1/fix") >= 2, "fixes after the resume", 60)
        facts["second"] = {t: list(m) for t, m in second.messages.items()}
        facts["second_info"] = second.server_info
        facts["t_kill"] = second.times[-1]
        second.kill()
        facts["stdout"], facts["stderr"] = fleet.communicate(timeout=300)
        facts["returncode"] = fleet.returncode
        slow2.close()
        attached.send_signal(signal.SIGTERM)
        facts["attached_rc"] = attached.wait(30)
    finally:
        if attached is not None and attached.poll() is None:
            attached.kill()
        if fleet.poll() is None:
            fleet.send_signal(signal.SIGINT)
            fleet.communicate(timeout=60)
    return facts


@pytest.mark.e2e
def test_run_foxglove_serves_the_fleet_in_sim_time(watched_run):
    ch = watched_run["channels"]
    assert ch["/vehicle/1/fix"]["schemaName"] == "foxglove.LocationFix"
    assert ch["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert ch["/scene/vehicle/2"]["schemaName"] == "foxglove.SceneUpdate"
    msgs = watched_run["viewer"]
    for vid in (1, 2):
        log_time, fix = msgs[f"/vehicle/{vid}/fix"][-1]
        assert fix["frame_id"] == f"vehicle/{vid}"
        assert log_time == fix["timestamp"]["sec"] * 10**9 + fix["timestamp"]["nsec"]
        assert log_time <= DURATION * 1e9  # sim time, not the wall clock
        assert abs(fix["latitude"] - 38.7) < 0.01 and abs(fix["longitude"] + 9.1) < 0.01
    frames = {f["child_frame_id"] for _, m in msgs["/tf"] for f in m["transforms"]}
    assert frames == {"vehicle/1", "vehicle/2"}
    assert msgs["/scene/map"][0][1]["entities"][0]["lines"]  # the paths


@pytest.mark.e2e
def test_pause_from_foxglove_holds_sim_time(watched_run):
    assert set(watched_run["held_times"]) == {watched_run["t_pause"]}
    assert watched_run["tf_while_paused"] == 0


@pytest.mark.e2e
def test_the_world_stamps_pause_and_resume_events_with_the_held_sim_time(watched_run):
    rec = load_recording(watched_run["out"])
    held = [e for e in rec.events if e.source == "world" and e.text.startswith("fleet ")]
    assert [e.text.split()[1] for e in held][:2] == ["pause", "resume"]
    # the clock held at t_pause (ns): both events carry that sim time, not 0
    assert all(abs(e.t * 1e9 - watched_run["t_pause"]) < 1e6 for e in held[:2])


@pytest.mark.e2e
def test_bridge_foxglove_attaches_to_a_running_fleet_and_resumes_it(watched_run):
    assert watched_run["second_info"]["name"] == f"shoal {watched_run['run_id']}"
    fixes = watched_run["second"]["/vehicle/1/fix"]
    assert fixes[-1][0] > watched_run["t_pause"]  # time went on after the app's resume
    assert abs(fixes[-1][1]["latitude"] - 38.7) < 0.01  # the run's --origin, from its scenario
    assert watched_run["attached_rc"] == 0


@pytest.mark.e2e
def test_killed_viewers_a_slow_one_and_a_killed_bridge_do_not_hold_the_fleet(watched_run):
    assert watched_run["returncode"] == 0, watched_run["stderr"]
    summary = json.loads((watched_run["out"] / "summary.json").read_text())
    assert summary["sim_time_s"] == pytest.approx(DURATION)
    assert watched_run["t_kill"] < DURATION * 1e9 * 0.75  # the last viewer died well before
    assert summary["failsafe"]["events"] == 0  # no command missed its tick
    foxglove = [p for p in summary["processes"] if p["role"] == "foxglove"]
    assert [p["exit_code"] for p in foxglove] == [-signal.SIGKILL]
    assert "goes on without Foxglove" in watched_run["stderr"]


@pytest.mark.e2e
def test_report_of_the_real_run_lists_every_vehicle(watched_run):
    assert main(["report", str(watched_run["out"])]) == 0
    page = (watched_run["out"] / "report.html").read_text()
    table = page.split("<tr><th>vehicle</th>", 1)[1].split("</table>", 1)[0]
    header = re.findall(r"<th>([^<]*)</th>", table.split("</tr>", 1)[0])
    rows = dict(re.findall(r"<tr><th>(\d+)</th>(.*?)</tr>", table))
    assert sorted(rows) == ["1", "2"]
    col = header.index("path_error_steady_mean")
    for cells in rows.values():
        float(re.findall(r"<td>([^<]*)</td>", cells)[col])  # a number for every vehicle
