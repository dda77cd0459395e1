"""Every scenario section's keys and their defaults (docs/scenarios.md): the one place a
default is written. Pure (no I/O, no imports of the rest of Shoal), so math modules read a
setting of a possibly partial scenario table with `setting` instead of repeating a default."""

from __future__ import annotations

from typing import Any

# Section -> defaults. A key not listed here is an error (catches typos), except in the
# free-form tables `controller` and `params` (checked by the controllers).
SECTIONS: dict[str, dict[str, Any]] = {
    "run": {
        "name": "",
        "duration": 120.0,  # s of sim time
        "control_rate": 10.0,  # Hz
        "physics_rate": 20.0,  # Hz, RK4 steps; an integer multiple of control_rate
        "mode": "lockstep",  # or "realtime"
        "seed": 0,
        "lockstep_timeout": 2.0,  # wall s the world waits for a command before the failsafe
        # realtime: SCHED_FIFO priority of the agents (the world one above); 0: normal scheduler
        "realtime_priority": 10,
        "steady_fraction": 0.5,  # 'steady' = the last half of the run (summary.json)
    },
    "world": {
        "current": [0.0, 0.0],  # constant ocean current [east, north], m/s (d_v of 2.20)
        "gust_sigma": 0.0,  # Gauss-Markov gust std, m/s
        "gust_tau": 30.0,  # gust correlation time, s
        "angular_disturbance": 0.0,  # d_omega, rad/s
        "noise_position": 0.0,  # measurement noise std, m
        "noise_heading": 0.0,  # rad
        "autopilot_tau": 0.0,  # inner-loop lag time constant, s (0: perfect tracking)
        "v_max": 1.7,  # forward speed saturation, m/s
        "v_min": -1.7,
        "omega_max": 1.0,  # rad/s
        "u_max": 5.0,  # integrator model: per-axis speed limit, m/s
        "failsafe_hold_s": 1.0,  # silent vehicle: hold the last command, then stop
        # geodetic origin of the local frame [lat, lon (deg), alt (m)]: maps, MAVLink, fixes
        "origin": [41.185, -8.704, 0.0],  # Porto de Leixoes
    },
    "network": {
        "path_rate": 1.0,  # Hz of PathInfo messages between vehicles
        # lockstep: within a tick, vehicles decide in priority order, each after the PathInfo
        # of this tick of its higher-priority neighbours (needs path_rate = control_rate)
        "priority_order": False,
        # Loss/latency emulation per link (shoal/net/links.py, docs/mpf.md); validated by
        # shoal.net.links_from_scenario, since a dict default is not type-checked here.
        "loss": {"model": "none"},  # none | bernoulli | gilbert_elliott | distance
        "latency": 0.0,  # s added to every message
        "jitter": 0.0,  # s, extra delay uniform in [0, jitter]
        "overrides": [],  # [{start, end, links, loss, latency, jitter}] by send time
    },
    "supervisor": {
        "rate": 1.0,  # Hz of the priority vector
    },
    "recorder": {
        "foxglove": True,
    },
    "restart": {  # launcher restart policy per role after a fault kill (docs/faults.md)
        "agent": True,
        "supervisor": True,
        "recorder": True,  # into a new segment; run.mcap is rebuilt at the end
        "bridge": True,
        "delay_s": 2.0,  # sim s from the kill to the restart (a kill's restart_after wins)
    },
    "cpf": {  # safe cooperative path following, thesis sec. 4.3 (docs/cpf.md)
        "safety_distance": 1.0,  # D_s, m (thesis: unstated)
    },
    "safety": {  # CBF safety, thesis sec. 4.1-4.2 (docs/safety.md)
        "body_axes": [2.0, 1.2],  # vehicle body ellipse [a (body x), b], m; params.body_axes
        "body_offset": 0.0,  # m ahead of the pose where the body ellipse is centred
        "obstacle_axis_ratio": 0.6,  # k = b/a of ellipses fitted to bounding boxes (Fig. 4.2)
        "sensor_range": 40.0,  # m, obstacle detection range of every vehicle
        "exact_check": False,  # world: exact ellipse/lane overlap check every physics step
    },
}

DEFAULT_CONTROLLER = "pf"  # a vehicle without `controller` in a scenario without [controller] name


def setting(scenario: dict[str, Any], path: str) -> Any:
    """The scenario's `section.key`, or its default if the table or key is absent."""
    section, key = path.split(".")
    table = scenario.get(section) or {}
    return table[key] if key in table else SECTIONS[section][key]
