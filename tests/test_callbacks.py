"""Zenoh callbacks neither block nor publish: with a process's main loop held (not running),
every message sent to it still lands in its inbox, each callback returns at once, and nothing
is published from a Zenoh thread. Released, the main loop handles the messages in order.

Each process is built in-process from its own `subscribe` function over a real Zenoh session.
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

import pytest
from fleet import SCENARIOS, wait_for

from agents import process as agent_process
from proto import (
    Clock,
    Command,
    Diagnostics,
    Event,
    Keys,
    PathInfo,
    Priorities,
    TickRecord,
    VehicleState,
    encode,
)
from shoal import scenario as scenario_mod
from shoal.recorder import process as recorder_mod
from shoal.runtime.node import Node
from shoal.runtime.transport import ZenohBus, ZenohOptions, free_port
from simworld import world as world_process
from supervisor import process as supervisor_process

CALLBACK_BOUND_S = 0.05  # a hand-over is a queue put (microseconds); 50 ms is "it blocked"
MESSAGES = 200


@pytest.fixture
def spy(monkeypatch):
    """Record how long each Zenoh callback took and which threads published."""
    main = threading.get_ident()
    record = {"durations": [], "off_main_publish": 0, "on_main_callback": 0, "samples": 0}
    subscribe, watch, publish = ZenohBus.subscribe, ZenohBus.watch_alive, ZenohBus.publish

    def timed(cb, counter=None):
        def wrapper(key, value):
            record["on_main_callback"] += threading.get_ident() == main
            t0 = time.perf_counter()
            cb(key, value)
            record["durations"].append(time.perf_counter() - t0)
            if counter:
                record[counter] += 1
        return wrapper

    monkeypatch.setattr(ZenohBus, "subscribe",
                        lambda self, k, cb, **kw: subscribe(self, k, timed(cb, "samples"), **kw))
    monkeypatch.setattr(ZenohBus, "watch_alive", lambda self, k, cb: watch(self, k, timed(cb)))

    def spied_publish(self, key, payload):
        record["off_main_publish"] += threading.get_ident() != main
        publish(self, key, payload)

    monkeypatch.setattr(ZenohBus, "publish", spied_publish)
    return record


def make_node(tmp_path: Path, role: str, ident: int, port: int) -> Node:
    sc = scenario_mod.load(SCENARIOS / "cmpf_auv.toml")
    path = tmp_path / "scenario.toml"
    scenario_mod.dump(sc, path)
    args = argparse.Namespace(run="cbtest", scenario=str(path), run_dir=str(tmp_path),
                              zenoh_mode="peer", connect=[], listen=[f"tcp/127.0.0.1:{port}"],
                              zenoh_user=None, zenoh_password_file=None)
    return Node(role, ident, args)


def traffic(keys: Keys) -> list[tuple[str, bytes]]:
    """MESSAGES messages (and a record per tick) on every key a fleet process listens to."""
    out = []
    for k in range(MESSAGES // 4):
        t = 0.1 * k
        states = [VehicleState(id=i, tick=k, t=t, pose=[5.0 * i, 0.0, 0.0], vel=[0.0, 0.0])
                  for i in (1, 2, 3)]
        clock = encode(Clock(tick=k, t=t, dt=0.1, states=states))
        cmd = encode(Command(id=1, tick=k, u=[0.0, 0.0], diag=Diagnostics(id=1, tick=k, t=t)))
        out += [(keys.clock, clock),
                (keys.path(2), encode(PathInfo(id=2, t=t, gamma=0.0, gamma_dot=1.0,
                                               pose=[5.0, 0.0, 0.0], u=[1.0, 0.0]))),
                (keys.cmd(1), cmd),
                (keys.record, encode(TickRecord(tick=k, t=t, keys=[keys.clock, keys.cmd(1)],
                                                payloads=[clock, cmd]))),
                (keys.events, encode(Event(t=t, text="x")))]
    out.append((keys.priorities, encode(Priorities(t=0.0, priorities={"1": 1}))))
    return out


def expected_items(subscribed: list[str], sent: list[tuple[str, bytes]]) -> int:
    from shoal.runtime.transport import _matches

    return sum(any(_matches(expr, key) for expr in subscribed) for key, _ in sent)


@pytest.mark.e2e
@pytest.mark.parametrize("role", ["agent", "world", "supervisor", "recorder"])
def test_callbacks_hand_over_while_the_loop_is_held(tmp_path, spy, role):
    port = free_port()
    node = make_node(tmp_path, role, 1 if role == "agent" else 0, port)
    subscribed: list[str] = []
    original = node.bus.subscribe
    node.bus.subscribe = lambda k, cb, **kw: (subscribed.append(k), original(k, cb, **kw))[1]
    if role == "agent":
        obj = agent_process.Agent(node, 1)
        agent_process.subscribe(node, obj)
    elif role == "world":
        obj = world_process.World(node, [])
        world_process.subscribe(node, obj)
    elif role == "supervisor":
        obj = supervisor_process.Supervisor(node)
        supervisor_process.subscribe(node, obj)
    else:
        obj = recorder_mod.Recorder(node, tmp_path / "run.mcap")
        recorder_mod.subscribe(node, obj)
    other = ZenohBus(ZenohOptions(connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        node.announce()
        seen = threading.Event()
        other.watch_alive(node.keys.alive(node.role, node.ident), lambda k, up: up and seen.set())
        assert seen.wait(20), "the process's token never reached the sender"
        # from here on (liveliness history may be handed over on the declaring thread)
        spy.update(durations=[], on_main_callback=0, off_main_publish=0, samples=0)
        sent = traffic(node.keys)
        for key, payload in sent:  # the main loop is held: nobody takes from the inbox
            other.publish(key, payload)
        want = expected_items(subscribed, sent)
        records = sum(key == node.keys.record for key, _ in sent) \
            if node.keys.record in subscribed else 0
        assert want > 0
        # count samples, not inbox items: a liveliness event in the inbox is not one of them
        wait_for(lambda: spy["samples"] >= want, f"{want} samples handed to the {role}",
                 timeout=30)
        assert node.inbox.qsize() >= want
        assert spy["on_main_callback"] == 0  # every callback ran on a Zenoh thread
        assert max(spy["durations"]) < CALLBACK_BOUND_S
        assert spy["off_main_publish"] == 0
        # released, the loop handles them on the main thread
        node.run_until(lambda: node.inbox.empty(), timeout=30)
        assert node.inbox.empty()
        if role == "agent":
            assert obj.state is not None and obj.state.tick == MESSAGES // 4 - 1
        elif role == "recorder":  # a record is written as its 2 items, on their own keys
            assert obj.count == want + records
        elif role == "supervisor":
            assert obj.ticks[1] == MESSAGES // 4 - 1
        assert spy["off_main_publish"] == 0
    finally:
        other.close()
        if role == "recorder":
            obj.close()
        node.close()
