"""The large-fleet scenarios (scenarios/circles_30.toml, circles_50.toml, cmpf_auv_30.toml,
cmpf_auv_50.toml), written from the 3-vehicle ones so that they differ only in the fleet:

* circles_N: the default scenario's PF law (2.28) on N circles of radius 10 m whose centres
  lie on a square grid 30 m apart (no two paths closer than 10 m), each vehicle starting 2 m
  outside its circle;
* cmpf_auv_N: cmpf_auv's cooperative MPF (sec. 3.3.3, fosm-do) with N AUVs at phases 2 pi i / N
  on the target-frame circle of radius 25 m, path variables at 1 Hz over a ring consensus
  topology (each AUV hears its two neighbours, as acoustic modems would), starting on a ring
  of radius 40 m around the target's start.

    .venv/bin/python -m benchmarks.fleet_scenarios   # rewrites the four files
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import tomli_w

ROOT = Path(__file__).resolve().parent.parent
SIZES = (30, 50)


def circles(n: int) -> dict[str, Any]:
    side = math.ceil(math.sqrt(n))
    vehicles = []
    for i in range(n):
        cx, cy = 30.0 * (i % side), 30.0 * (i // side)
        vehicles.append({"id": i + 1, "start": [cx + 12.0, cy, 1.57],
                         "path": {"kind": "circle", "center": [cx, cy], "radius": 10.0}})
    return {"name": f"circles_{n}",
            "description": f"{n} vehicles following circles (PF law 2.28), a scale test",
            "run": {"duration": 120.0, "control_rate": 10.0, "physics_rate": 20.0},
            "controller": {"name": "pf", "kp": [0.5, 0.5], "eps": [1.0, 0.0], "v_d": 1.0,
                           "k_e": 0.5},
            "vehicles": vehicles}


def cmpf(n: int) -> dict[str, Any]:
    ring = [[i, i % n + 1] for i in range(1, n + 1)]
    vehicles = []
    for i in range(n):
        a = 2 * math.pi * i / n
        vehicles.append({"id": i + 1,
                         "start": [60.0 + 40.0 * math.cos(a), 40.0 * math.sin(a), a + 1.57],
                         "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 25.0,
                                  "phase": a}})
    return {"name": f"cmpf_auv_{n}",
            "description": f"{n} AUVs, cooperative MPF around a target, 1 Hz path variables "
                           "over a ring (thesis 3.3.3), a scale test",
            "run": {"duration": 600.0, "control_rate": 10.0, "physics_rate": 50.0},
            "world": {"current": [0.1, 0.1]},
            "network": {"path_rate": 1.0, "loss": {"model": "none"}},
            "controller": {"name": "fosm-do", "kp": [0.2, 0.2], "eps": [1.0, 0.0], "k_e": 2.0,
                           "v_d": 1.0, "rho": 0.2, "eps_w": 0.5, "k_c": 0.1,
                           "do_rise_time": 20.0, "target_timeout": 10.0, "topology": ring},
            "targets": [{"id": 100, "start": [60.0, 0.0, -math.pi / 2], "center": [0.0, 0.0],
                         "radius": 60.0, "speed": 0.5, "clockwise": True,
                         "report_rate": 1.0}],
            "vehicles": vehicles}


def write(path: Path, scenario: dict[str, Any]) -> None:
    header = (f"# {scenario['description']}.\n# Written by `python -m benchmarks.fleet_scenarios`"
              " (the layout is described there); keys: docs/scenarios.md.\n")
    path.write_text(header + tomli_w.dumps(scenario))


def main() -> None:
    for n in SIZES:
        for make in (circles, cmpf):
            sc = make(n)
            write(ROOT / "scenarios" / f"{sc['name']}.toml", sc)
            print(f"written scenarios/{sc['name']}.toml")


if __name__ == "__main__":
    main()
