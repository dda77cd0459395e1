"""Fleet security through a real router (`shoal run --router`, auth + ACL on by default)."""

import json
import os
import stat

import pytest
from fleet import run_info, start_fleet, stop_fleet, wait_for

from shoal.runtime.transport import ZenohBus, ZenohOptions

pytestmark = pytest.mark.e2e


def _session(info, run_dir, user, password=None, timeout_ms=10000):
    if password is None:
        password = (run_dir / "credentials" / f"{user}.password").read_text().strip()
    return ZenohBus(ZenohOptions(mode="client", connect=[info["endpoint"]], user=user,
                                 password=password, extra={"connect/timeout_ms": timeout_ms}))


def test_wrong_credentials_and_foreign_keys_get_nothing_through(tmp_path):
    out = tmp_path / "run"
    proc = start_fleet(out, "--router", "--duration", "100000")
    try:
        info = run_info(out)
        assert info["auth"] is True
        creds = out / "credentials"
        assert stat.S_IMODE(os.stat(creds / "dictionary").st_mode) == 0o600
        root = f"shoal/{info['run_id']}"
        seen: list[bytes] = []
        watch = wait_for(lambda: _try(lambda: _session(info, out, "launcher")), "the router")
        watch.subscribe(f"{root}/vehicle/*/cmd", lambda k, p: seen.append(p))
        wait_for(lambda: len(seen) > 10, "the fleet's commands through the router")

        try:  # a wrong password: refused at connection (or, if opened, nothing delivered)
            intruder = _session(info, out, "agent-1", password="wrong", timeout_ms=1500)
        except Exception:
            intruder = None
        if intruder is not None:
            for _ in range(20):
                intruder.publish(f"{root}/vehicle/1/cmd", b"wrong-credentials")
            intruder.close()

        agent1 = _session(info, out, "agent-1")  # authenticated, but not vehicle 2
        for _ in range(20):
            agent1.publish(f"{root}/vehicle/2/cmd", b"foreign-key")
            agent1.publish(f"{root}/vehicle/1/cmd", b"own-key")
        wait_for(lambda: seen.count(b"own-key") == 20, "agent-1's puts on its own key")
        agent1.close()
        stderr = stop_fleet(watch, info["run_id"], proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert b"foreign-key" not in seen and b"wrong-credentials" not in seen
    s = json.loads((out / "summary.json").read_text())
    # the world heard exactly the 20 garbage commands that were allowed through (own key)
    assert s["messages"]["by_class"]["malformed_dropped"] == {"cmd": 20}


def test_no_one_declares_another_vehicles_liveliness(tmp_path):
    """agent-1's token for vehicle 2 (or a vehicle 9 that does not exist) is refused at the
    router, so no process sees it; a token the user may declare goes through (the control)."""
    out = tmp_path / "run"
    from shoal.runtime.transport import free_port

    # with a MAVLink bridge (to a port nobody reads): its user has tokens of its own kind
    proc = start_fleet(out, "--router", "--duration", "100000", "--mavlink",
                       f"udpout:127.0.0.1:{free_port()}")
    try:
        info = run_info(out)
        alive = f"shoal/{info['run_id']}/alive"
        events: list[tuple[str, bool]] = []
        watch = wait_for(lambda: _try(lambda: _session(info, out, "launcher")), "the router")
        watch.watch_alive(f"{alive}/**", lambda k, up: events.append((k, up)))
        ticks: list[bytes] = []
        watch.subscribe(f"shoal/{info['run_id']}/world/progress", lambda k, p: ticks.append(p))
        wait_for(lambda: ticks, "the fleet under way (every process up, the bridge too)")
        assert (f"{alive}/agent/2", True) in events
        agent1 = _session(info, out, "agent-1")
        agent1.token(f"{alive}/agent/9")  # a vehicle that is not there
        agent1.token(f"{alive}/world/0")  # a second world
        bridge = _session(info, out, "bridge")
        bridge.token(f"{alive}/agent/8")  # the MAVLink bridge speaking for a vehicle
        foxglove = _session(info, out, "foxglove")
        foxglove.token(f"{alive}/bridge/foxglove")  # its own key (no Foxglove bridge runs): allowed
        wait_for(lambda: (f"{alive}/bridge/foxglove", True) in events, "the allowed token")
        # the control token went through the same router after the refused ones were declared
        assert (f"{alive}/agent/9", True) not in events
        assert (f"{alive}/agent/8", True) not in events
        assert [e for e in events if e[0] == f"{alive}/world/0"] == [(f"{alive}/world/0", True)]
        agent1.close()
        bridge.close()
        foxglove.close()
        stderr = stop_fleet(watch, info["run_id"], proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr


def _try(make):
    try:
        return make()
    except Exception:
        return None
