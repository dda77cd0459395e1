"""RUN_DIR/summary.json from the stats and series files the processes leave behind.

Every key is documented in docs/summary.md. Sections are small functions of a RunData, so a
feature adds its keys by adding a function to SECTIONS.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from shoal.results.summary.core import basic, messages, qp, timing, vehicles
from shoal.results.summary.cpf import cpf
from shoal.results.summary.data import RunData
from shoal.results.summary.faults import fault_summary
from shoal.results.summary.mpf import coordination, links, mpf_vehicles
from shoal.results.summary.router import outage_summary
from shoal.results.summary.safety import goals, safety
from shoal.runtime.node import json_default

SECTIONS: list[Callable[[RunData], dict[str, Any]]] = [basic, timing, vehicles, messages, qp, cpf,
                                                       mpf_vehicles, coordination, links,
                                                       fault_summary, outage_summary, safety,
                                                       goals]


def build_summary(d: RunData) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for section in SECTIONS:
        part = section(d)
        if "vehicles" in part and "vehicles" in out:  # a section adds keys to vehicle rows
            rows = {r["id"]: r for r in out["vehicles"]}
            for r in part.pop("vehicles"):
                if r["id"] in rows:
                    rows[r["id"]].update(r)
                else:
                    out["vehicles"].append(r)
        out.update(part)
    return out


def write_summary(d: RunData) -> dict[str, Any]:
    summary = build_summary(d)
    (d.run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary
