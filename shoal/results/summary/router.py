"""Summary key of router faults (docs/summary.md, "Router outages"): `outages`, one row per
router kill or router-link cut, from the launcher's RUN_DIR/faults.json."""

from __future__ import annotations

import json
from typing import Any


def outage_summary(d: Any) -> dict[str, Any]:
    path = d.run_dir / "faults.json"
    if not path.exists():
        return {"outages": []}
    return {"outages": json.loads(path.read_text()).get("outages", [])}
