"""The Foxglove layout for Shoal's channels: docs/foxglove-layout.json, in the format the app
exports and imports (Layouts > Import from file: panel configs by id and the mosaic tree).

3D panel following the `world` frame (map, vehicles, targets, obstacles), a map of the vehicles'
LocationFix tracks, plots of the path error and of the barrier minima per vehicle, the log of
events, and pause/resume buttons (services of the live bridge, docs/operations.md). Written for
vehicles 1..3 (the default scenario); the panels' settings take more.

    python -m shoal.foxglove.layout > docs/foxglove-layout.json
"""

from __future__ import annotations

import json
from typing import Any

BARRIERS = ("barrier_min_vehicle", "barrier_min_lane", "barrier_min_obstacle")
DEFAULT_VEHICLES = [1, 2, 3]


def _plot(series: list[tuple[str, str]]) -> dict[str, Any]:
    return {"paths": [{"value": v, "label": label, "enabled": True,
                       "timestampMethod": "receiveTime"} for v, label in series],
            "showLegend": True, "legendDisplay": "floating", "showXAxisLabels": True,
            "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp"}


def _split(direction: str, first: Any, second: Any, percent: float) -> dict[str, Any]:
    return {"direction": direction, "first": first, "second": second,
            "splitPercentage": percent}


def layout(vehicle_ids: list[int]) -> dict[str, Any]:
    """The layout for vehicles `vehicle_ids`, as a json-ready dict."""
    scenes = ["/scene/map", *(f"/scene/vehicle/{v}" for v in vehicle_ids), "/scene/target/1",
              "/scene/obstacles"]

    def diag(v: int, name: str) -> str:
        return f"/vehicle/{v}/diagnostics.values.{name}"

    config = {
        "3D!world": {"followTf": "world", "followMode": "follow-none",
                     "topics": {t: {"visible": True} for t in scenes},
                     "layers": {"grid": {"visible": True, "layerId": "foxglove.Grid",
                                         "frameId": "world", "size": 100, "divisions": 20}}},
        "map!fixes": {"layer": "map", "zoomLevel": 17, "disabledTopics": [],
                      "followTopic": f"/vehicle/{vehicle_ids[0]}/fix" if vehicle_ids else ""},
        "Plot!path_error": _plot([(diag(v, "path_error"), f"|e| vehicle {v}")
                                  for v in vehicle_ids]),
        "Plot!barriers": _plot([(diag(v, b), f"{b.removeprefix('barrier_min_')} {v}")
                                for v in vehicle_ids for b in BARRIERS]),
        "RosOut!events": {"topicToRender": "/events", "minLogLevel": 1, "searchTerms": []},
        "CallService!pause": {"serviceName": "pause", "requestPayload": "{}",
                              "buttonText": "pause (live)", "layout": "horizontal"},
        "CallService!resume": {"serviceName": "resume", "requestPayload": "{}",
                               "buttonText": "resume (live)", "layout": "horizontal"},
    }
    right = _split("column", "map!fixes", _split(
        "column", "Plot!path_error", _split(
            "column", "Plot!barriers",
            _split("row", "CallService!pause", "CallService!resume", 50), 80), 50), 40)
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": _split("row", _split("column", "3D!world", "RosOut!events", 75),
                             right, 60)}


def layout_json(vehicle_ids: list[int]) -> str:
    return json.dumps(layout(vehicle_ids), indent=1) + "\n"


if __name__ == "__main__":
    print(layout_json(DEFAULT_VEHICLES), end="")
