"""FoxgloveConverter: what a Foxglove user sees for each fleet message, and its rate limits."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from synthetic_run import SCENARIO, write_run

from proto import Diagnostics, Event, PathInfo, VehicleState
from shoal.errors import ScenarioError
from shoal.foxglove.channels import SCENE_HZ, FoxgloveConverter, topics_of
from shoal.mavlink.geo import DEFAULT_ORIGIN, Origin, geodetic_from_local, origin_of
from shoal.scenario import load

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def conv(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO)
    return FoxgloveConverter(load(tmp_path / "s.toml"))


def state(t: float, vid: int = 1) -> VehicleState:
    return VehicleState(id=vid, tick=int(t * 10), t=t, pose=[10.0, 0.0, math.pi / 2],
                        vel=[1.0, 0.0])


def test_scene_and_fix_at_most_scene_hz_pose_every_state(conv):
    topics = [topic for k in range(31) for topic, _, _ in conv.convert("k", state(k / 10), k / 10)]
    assert topics.count("/vehicle/1/pose") == 31
    assert topics.count("/scene/vehicle/1") == int(3.0 * SCENE_HZ) + 1
    assert topics.count("/vehicle/1/fix") == int(3.0 * SCENE_HZ) + 1
    assert topics.count("/scene/map") == 1


def test_vehicle_scene_has_heading_barrier_and_virtual_point(conv):
    conv.convert("k", PathInfo(id=1, t=0.0, gamma=10 * math.pi, gamma_dot=1.0,
                               pose=[0, 0, 0], u=[0, 0]), 0.0)
    out = {topic: payload for topic, _, payload in conv.convert("k", state(0.5), 0.5)}
    e = out["/scene/vehicle/1"]["entities"][0]
    assert e["arrows"][0]["pose"]["orientation"]["z"] == pytest.approx(math.sin(math.pi / 4))
    loop = e["lines"][0]
    assert loop["type"] == 1
    assert max(math.hypot(p["x"] - 10.0, p["y"]) for p in loop["points"]) == pytest.approx(2.0)
    vp = e["spheres"][0]["pose"]["position"]  # gamma = half the circle of radius 10
    assert (vp["x"], vp["y"]) == pytest.approx((-10.0, 0.0), abs=1e-9)
    fix = out["/vehicle/1/fix"]
    assert (fix["latitude"], fix["longitude"]) == pytest.approx(
        geodetic_from_local(10.0, 0.0, DEFAULT_ORIGIN))
    json.dumps(out)  # the recorder writes these as json


def test_diagnostics_and_events(conv):
    diag = Diagnostics(id=2, tick=3, t=0.3, values={"path_error": 0.4}, qp_status="solved")
    [(topic, schema, payload)] = [o for o in conv.convert("k", diag, 0.3)
                                  if o[0] != "/scene/map"]
    assert (topic, schema, payload["values"]) == ("/vehicle/2/diagnostics",
                                                  "shoal.Diagnostics", {"path_error": 0.4})
    assert payload["timestamp"] == {"sec": 0, "nsec": 300_000_000}
    [(topic, schema, log)] = conv.convert("k", Event(t=1.0, level="error", source="v2",
                                                     text="QP infeasible"), 1.0)
    assert (topic, schema, log["level"], log["message"]) == ("/events", "foxglove.Log", 4,
                                                             "QP infeasible")


def test_transform_tree_and_fix_in_the_vehicle_frame_with_compass_heading(conv):
    out = {topic: payload for topic, _, payload in conv.convert("k", state(0.5), 0.5)}
    [tf] = out["/tf"]["transforms"]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "vehicle/1")
    assert (tf["translation"]["x"], tf["translation"]["y"]) == (10.0, 0.0)
    assert tf["rotation"]["z"] == pytest.approx(math.sin(math.pi / 4))  # psi = pi/2: north
    fix = out["/vehicle/1/fix"]
    assert fix["frame_id"] == "vehicle/1"
    assert fix["heading"] == pytest.approx(0.0)  # facing north
    east = VehicleState(id=1, tick=10, t=1.0, pose=[0.0, 0.0, 0.0], vel=[1.0, 0.0])
    fix = {t: p for t, _, p in conv.convert("k", east, 1.0)}["/vehicle/1/fix"]
    assert fix["heading"] == pytest.approx(math.pi / 2)  # clockwise from north


def test_fixes_use_the_scenario_origin(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO)
    sc = load(tmp_path / "s.toml", ["world.origin=[38.7, -9.1, 12.0]"])
    out = {t: p for t, _, p in FoxgloveConverter(sc).convert("k", state(0.0), 0.0)}
    fix = out["/vehicle/1/fix"]
    assert (fix["latitude"], fix["longitude"]) == pytest.approx(
        geodetic_from_local(10.0, 0.0, Origin(38.7, -9.1, 12.0)))
    assert fix["altitude"] == 12.0
    with pytest.raises(ScenarioError, match="world.origin"):
        FoxgloveConverter(load(tmp_path / "s.toml", ["world.origin=[95.0, 0.0, 0.0]"]))
    assert origin_of(sc, "41.0,-8.0") == Origin(41.0, -8.0)  # a bridge's --origin wins
    assert origin_of(sc) == Origin(38.7, -9.1, 12.0)
    assert origin_of(load(tmp_path / "s.toml")) == DEFAULT_ORIGIN  # Leixoes by default


def test_the_live_bridge_advertises_every_topic_the_converter_writes(tmp_path):
    written = write_run(tmp_path)
    known = dict(topics_of(load(tmp_path / "scenario.toml", features=False)))
    json_topics = {t for t in written if not t.startswith("shoal/")}
    assert json_topics <= set(known)


def mosaic_leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else [
        *mosaic_leaves(node["first"]), *mosaic_leaves(node["second"])]


def test_the_layout_in_docs_shows_the_channels_the_default_run_has():
    from shoal.foxglove.layout import DEFAULT_VEHICLES, layout_json

    text = (ROOT / "docs" / "foxglove-layout.json").read_text()
    assert text == layout_json(DEFAULT_VEHICLES)  # regenerated: python -m shoal.foxglove.layout
    doc = json.loads(text)
    assert sorted(mosaic_leaves(doc["layout"])) == sorted(doc["configById"])
    default = load(ROOT / "scenarios" / "default.toml", features=False)
    assert [v["id"] for v in default["vehicles"]] == DEFAULT_VEHICLES
    topics = dict(topics_of(default) + [("/scene/target/1", "foxglove.SceneUpdate")])
    cfg = doc["configById"]
    assert cfg["3D!world"]["followTf"] == "world"
    assert set(cfg["3D!world"]["topics"]) <= set(topics)
    series = [p["value"] for k in ("Plot!path_error", "Plot!barriers") for p in cfg[k]["paths"]]
    assert {s.split(".", 1)[0] for s in series} == {f"/vehicle/{v}/diagnostics" for v in (1, 2, 3)}
    assert cfg["RosOut!events"]["topicToRender"] == "/events"
    assert {cfg[k]["serviceName"] for k in cfg if k.startswith("CallService")} == {"pause",
                                                                                   "resume"}
