"""`shoal run --mavlink` with a real ground station (MAVProxy, headless) on the default fleet.

One realtime run: MAVProxy detects every vehicle; a pymavlink client behind MAVProxy pauses the
fleet with MAV_CMD_DO_PAUSE_CONTINUE, watches sim time (GLOBAL_POSITION_INT.time_boot_ms is the
vehicles' sim time) hold, resumes it, then the bridge is killed with SIGKILL and the run must
still reach its end. Positions in MAVProxy's telemetry log are checked against the world's own
series, and the pause against the Clock channel of the recording.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from fleet import start_fleet, wait_for
from mavproxy import INSTALL, MAVPROXY, start_mavproxy
from mcap.reader import make_reader

from proto import Clock, Keys, decode
from shoal.runtime.transport import free_port

pytestmark = [pytest.mark.e2e,
              pytest.mark.skipif(not MAVPROXY.exists(), reason=f"MAVProxy missing: {INSTALL}")]

DURATION = 12.0
HOLD_HEARTBEATS = 3  # the paused window: three 1 Hz heartbeats of one system (>= 2 s wall)


@dataclass
class Gcs:
    """A pymavlink client behind MAVProxy's --out: what a ground-station user sees."""

    conn: object
    sim_ms: dict[int, int] = field(default_factory=dict)  # sysid -> latest time_boot_ms
    beats: dict[int, int] = field(default_factory=dict)  # sysid -> heartbeats seen

    def poll(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            src = msg.get_srcSystem()
            if msg.get_type() == "GLOBAL_POSITION_INT":
                self.sim_ms[src] = max(self.sim_ms.get(src, 0), msg.time_boot_ms)
            elif msg.get_type() == "HEARTBEAT":
                self.beats[src] = self.beats.get(src, 0) + 1

    def sim_t(self) -> float:
        self.poll()
        return max(self.sim_ms.values(), default=0) / 1000.0

    def command(self, sysid: int, param1: float, mav) -> object:
        """MAV_CMD_DO_PAUSE_CONTINUE (0 pause, 1 continue), resent until acknowledged."""
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            self.conn.mav.command_long_send(sysid, 1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, param1,
                                            0, 0, 0, 0, 0, 0)
            ack = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.target_system == 250:
                return ack
        raise AssertionError("no COMMAND_ACK through MAVProxy")


def steady_time(gcs: Gcs):
    """Predicate: the sim time the GCS sees, once two polls in a row (0.5 s of wall apart, where
    realtime would advance 0.5 s) show the same value."""
    last = [-1.0]

    def check() -> float | None:
        t = gcs.sim_t()
        same, last[0] = t == last[0], t
        return t if same else None

    return check


@pytest.fixture(scope="module")
def mav():
    pytest.importorskip("pymavlink", reason=f"pymavlink missing: {INSTALL}")
    from pymavlink import mavutil

    import shoal.mavlink  # noqa: F401  (MAVLink 2 before pymavlink)

    return mavutil


@pytest.fixture(scope="module")
def gcs_run(tmp_path_factory, mav):
    tmp = tmp_path_factory.mktemp("mavlink")
    gport, cport = free_port(), free_port()
    mavproxy, lines = start_mavproxy(tmp, gport, cport)
    out = tmp / "run"
    fleet = start_fleet(out, "--mavlink", f"udpout:127.0.0.1:{gport}", "--mode", "realtime",
                        "--duration", str(DURATION), "--seed", "1")
    gcs = Gcs(mav.mavlink_connection(f"udpin:127.0.0.1:{cport}", source_system=250))
    m = mav.mavlink
    facts: dict = {"out": out, "tlog": tmp / "mav.tlog"}
    try:
        def detected() -> set[int]:
            return {int(s) for s in re.findall(r"Detected vehicle (\d+):1", "".join(lines))}
        facts["detected"] = wait_for(lambda: detected() >= {1, 2, 3} and detected(),
                                     "MAVProxy to detect vehicles 1, 2, 3", 60)
        wait_for(lambda: gcs.sim_t() > 1.0, "telemetry at sim t > 1 s", 30)

        facts["pause_ack"] = gcs.command(1, 0, m)
        facts["t_pause"] = wait_for(steady_time(gcs), "sim time to hold after the pause", 10,
                                    poll=0.5)
        beats0 = gcs.beats.get(2, 0)
        wall0 = time.monotonic()
        wait_for(lambda: gcs.sim_t() >= 0 and gcs.beats.get(2, 0) >= beats0 + HOLD_HEARTBEATS,
                 "heartbeats while paused", 15)
        facts["held_wall_s"] = time.monotonic() - wall0
        facts["t_after_hold"] = gcs.sim_t()

        facts["resume_ack"] = gcs.command(1, 1, m)
        wait_for(lambda: gcs.sim_t() > facts["t_pause"] + 1.0, "sim time to advance again", 15)

        procs = json.loads((out / "processes.json").read_text())
        bridge = next(p for p in procs if p["role"] == "bridge")
        facts["t_kill"] = gcs.sim_t()
        os.kill(bridge["pid"], signal.SIGKILL)
        facts["stdout"], facts["stderr"] = fleet.communicate(timeout=120)
        facts["returncode"] = fleet.returncode
    finally:
        if fleet.poll() is None:
            fleet.send_signal(signal.SIGINT)
            fleet.communicate(timeout=60)
        gcs.conn.close()
        os.killpg(mavproxy.pid, signal.SIGTERM)
        mavproxy.wait(10)
    return facts


def test_run_completes_after_the_bridge_is_killed(gcs_run):
    assert gcs_run["returncode"] == 0, gcs_run["stderr"]
    assert gcs_run["t_kill"] < DURATION - 3.0  # killed well before the end ...
    summary = json.loads((gcs_run["out"] / "summary.json").read_text())
    assert summary["sim_time_s"] == pytest.approx(DURATION)  # ... and the fleet went on
    bridge = [p for p in summary["processes"] if p["role"] == "bridge"]
    assert [p["exit_code"] for p in bridge] == [-signal.SIGKILL]
    assert "bridge" in gcs_run["stderr"] and "goes on" in gcs_run["stderr"]


def test_mavproxy_detects_one_vehicle_per_member_with_sysid_and_type(gcs_run, mav):
    assert gcs_run["detected"] == {1, 2, 3}
    log = mav.mavlink_connection(str(gcs_run["tlog"]))
    types: dict[int, set[int]] = {}
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        if msg.get_srcSystem() != 255:  # MAVProxy's own heartbeat
            types.setdefault(msg.get_srcSystem(), set()).add(msg.type)
    sub = mav.mavlink.MAV_TYPE_SUBMARINE  # default.toml: three AUVs, sysid = id
    assert types == {1: {sub}, 2: {sub}, 3: {sub}}


def test_tlog_positions_match_the_world_to_1_m(gcs_run, mav):
    from shoal.mavlink.geo import DEFAULT_ORIGIN, local_from_geodetic

    world = np.load(gcs_run["out"] / "series" / "world.npz")
    t, poses = world["t"], world["pose"].reshape(len(world["t"]), -1, 3)
    dt = t[1] - t[0]
    log = mav.mavlink_connection(str(gcs_run["tlog"]))
    errors: dict[int, list[float]] = {1: [], 2: [], 3: []}
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        sysid = msg.get_srcSystem()
        k = int(round(msg.time_boot_ms / 1000.0 / dt))
        assert abs(t[k] - msg.time_boot_ms / 1000.0) < 1e-3  # a tick of the world's series
        east, north = local_from_geodetic(msg.lat / 1e7, msg.lon / 1e7, DEFAULT_ORIGIN)
        want = poses[k, sysid - 1, :2]
        errors[sysid].append(math.hypot(east - want[0], north - want[1]))
    print({s: f"{len(e)} fixes, max {max(e):.3f} m" for s, e in errors.items()})
    assert all(len(e) >= 10 for e in errors.values())
    assert max(max(e) for e in errors.values()) < 1.0


def test_pause_holds_sim_time_and_resume_continues(gcs_run, mav):
    m = mav.mavlink
    for ack in (gcs_run["pause_ack"], gcs_run["resume_ack"]):
        assert (ack.command, ack.result) == (m.MAV_CMD_DO_PAUSE_CONTINUE, m.MAV_RESULT_ACCEPTED)
    # the ground station saw sim time stand still for >= 2 s of wall time
    assert gcs_run["held_wall_s"] >= HOLD_HEARTBEATS - 1
    assert gcs_run["t_after_hold"] == gcs_run["t_pause"]

    run_id = json.loads((gcs_run["out"] / "run.json").read_text())["run_id"]
    clocks = []  # (wall s = the recorder's publish_time, Clock) of the recording
    with open(gcs_run["out"] / "run.mcap", "rb") as fh:
        for _, _ch, message in make_reader(fh).iter_messages(topics=[Keys(run_id).clock]):
            clocks.append((message.publish_time / 1e9, decode(message.data, Clock)))
    clocks.sort(key=lambda wc: wc[0])
    paused = [(w, c) for w, c in clocks if c.paused]
    assert paused and len({c.t for _, c in paused}) == 1  # one held instant
    held_t = paused[0][1].t
    assert paused[-1][0] - paused[0][0] >= HOLD_HEARTBEATS - 1
    ticks = [c.t for _, c in clocks if not c.paused and not c.final]
    assert ticks == sorted(ticks) and ticks[-1] == pytest.approx(DURATION)
    dt = ticks[1] - ticks[0]
    assert np.allclose(np.diff(ticks), dt)  # no tick lost or repeated across the pause
    # realtime resumes at the real-time pace (no catch-up burst for the time held)
    resume_w = next(w for w, c in clocks if not c.paused and c.t > held_t)
    one_s_later = next(w for w, c in clocks if not c.paused and c.t >= held_t + 1.0)
    assert one_s_later - resume_w >= 0.8
