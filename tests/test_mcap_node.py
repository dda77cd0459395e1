"""A recording with the Foxglove channels, read by an independent MCAP implementation
(npm @mcap/core in Node.js, which also checks the CRCs): channels, schemas and counts must be
what Shoal wrote. First a synthetic recording with every channel kind, then the real recording
of a short run of every scenario in scenarios/ (e2e)."""

from __future__ import annotations

import datetime as dt
import json
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
from fleet import SCENARIOS, run_fleet
from mcap.reader import make_reader
from synthetic_run import RUN, write_run

import shoal
from shoal.foxglove.channels import SCHEMAS
from shoal.recorder.recover import recover
from shoal.scenario import load

NODE_DIR = Path(__file__).parent / "node"
SCENARIO_SECONDS = 3.0  # sim seconds per scenario: enough for every channel to appear


@pytest.fixture(scope="module")
def node_reader() -> Path:
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("Node.js/npm not installed: the independent MCAP reader needs them")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").exists():
        subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=NODE_DIR, check=True,
                       capture_output=True, timeout=300)
    return NODE_DIR / "read_mcap.mjs"


def read_with_node(reader: Path, mcap: Path) -> dict:
    out = subprocess.run(["node", str(reader), str(mcap)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_node_reader_sees_the_channels_schemas_and_counts_python_wrote(tmp_path, node_reader):
    written = write_run(tmp_path)
    seen = read_with_node(node_reader, tmp_path / "run.mcap")
    channels = {c["topic"]: c for c in seen["channels"]}
    assert set(channels) == set(written)
    assert {t: c["count"] for t, c in channels.items()} == dict(written)
    assert seen["message_count"] == sum(written.values())
    assert seen["ordered"]

    for topic, ch in channels.items():
        if topic.startswith(f"shoal/{RUN}/"):
            assert (ch["message_encoding"], ch["schema_name"]) == ("msgpack", "")
        else:
            assert ch["message_encoding"] == "json"
            assert ch["schema_encoding"] == "jsonschema"
            assert ch["schema_name"] in SCHEMAS and ch["schema_title"] == ch["schema_name"]
    schema_of = {t: c["schema_name"] for t, c in channels.items()}
    for vid in (1, 2, 3):
        assert schema_of[f"/vehicle/{vid}/pose"] == "foxglove.PoseInFrame"
        assert schema_of[f"/vehicle/{vid}/fix"] == "foxglove.LocationFix"
        assert schema_of[f"/scene/vehicle/{vid}"] == "foxglove.SceneUpdate"
        assert schema_of[f"/vehicle/{vid}/diagnostics"] == "shoal.Diagnostics"
    assert schema_of["/scene/map"] == "foxglove.SceneUpdate"
    assert schema_of["/scene/target/1"] == "foxglove.SceneUpdate"
    assert schema_of["/scene/obstacles"] == "foxglove.SceneUpdate"
    assert schema_of["/events"] == "foxglove.Log"
    assert schema_of["/priorities"] == "shoal.Priorities"
    assert schema_of["/tf"] == "foxglove.FrameTransforms"

    first_map = channels["/scene/map"]["first"]["entities"][0]
    assert len(first_map["lines"]) == 4  # 3 paths and 1 lane limit
    vehicle = channels["/scene/vehicle/1"]["first"]["entities"][0]
    assert len(vehicle["arrows"]) == 1 and vehicle["lines"][0]["type"] == 1  # barrier loop
    assert channels["/events"]["first"]["message"] == "run started"
    tf = channels["/tf"]["first"]["transforms"]
    assert [(f["parent_frame_id"], f["child_frame_id"]) for f in tf] == [
        ("world", f"vehicle/{vid}") for vid in (1, 2, 3)]
    assert channels["/vehicle/2/fix"]["first"]["frame_id"] == "vehicle/2"


def check_stands_alone(seen: dict, run_id: str, scenario: dict) -> None:
    """The metadata record and the scenario attachment, as the Node reader decoded them."""
    meta = seen["metadata"]["shoal"]
    assert meta["run_id"] == run_id and meta["scenario"] == scenario["name"]
    assert (meta["seed"], meta["mode"]) == (str(scenario["run"]["seed"]), scenario["run"]["mode"])
    assert meta["shoal_version"] == shoal.__version__
    assert meta["origin"] == ",".join(repr(float(v)) for v in scenario["world"]["origin"])
    assert dt.datetime.fromisoformat(meta["wall_start"]).tzinfo is not None
    [att] = seen["attachments"]
    assert (att["name"], att["media_type"]) == ("scenario.toml", "application/toml")
    assert tomllib.loads(att["text"]) == scenario  # the resolved scenario, every default in


def test_node_reader_sees_the_metadata_and_the_scenario_attachment(tmp_path, node_reader):
    write_run(tmp_path)
    seen = read_with_node(node_reader, tmp_path / "run.mcap")
    check_stands_alone(seen, RUN, load(tmp_path / "scenario.toml", features=False))


def python_counts(mcap: Path) -> dict[str, int]:
    """topic -> messages, by reading every message with Python's mcap reader."""
    counts: dict[str, int] = {}
    with open(mcap, "rb") as fh:
        reader = make_reader(fh)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        counts = dict.fromkeys(topics, 0)
        for _schema, channel, _message in reader.iter_messages():
            counts[channel.topic] += 1
    return counts


def _small(path: Path) -> bool:
    """The large-fleet scale scenarios write the same channels, per vehicle; their own test is
    tests/test_scale_e2e.py."""
    return len(load(path, features=False)["vehicles"]) <= 10


@pytest.mark.e2e
@pytest.mark.parametrize("scenario", sorted(p.stem for p in SCENARIOS.glob("*.toml")
                                            if _small(p)))
def test_real_recording_of_every_scenario_opens_in_the_node_reader(tmp_path, node_reader,
                                                                   scenario):
    run = run_fleet(tmp_path / "run", str(SCENARIOS / f"{scenario}.toml"), "--duration",
                    str(SCENARIO_SECONDS), timeout=300)
    assert run.proc.returncode == 0, run.proc.stderr
    seen = read_with_node(node_reader, run.run_dir / "run.mcap")
    channels = {c["topic"]: c for c in seen["channels"]}
    assert {t: c["count"] for t, c in channels.items()} == python_counts(run.run_dir / "run.mcap")
    schema_of = {t: c["schema_name"] for t, c in channels.items()}
    sc = load(SCENARIOS / f"{scenario}.toml", features=False)
    for v in sc["vehicles"]:
        vid = v["id"]
        assert schema_of[f"/scene/vehicle/{vid}"] == "foxglove.SceneUpdate"
        assert schema_of[f"/vehicle/{vid}/fix"] == "foxglove.LocationFix"
        assert schema_of[f"/vehicle/{vid}/pose"] == "foxglove.PoseInFrame"
        assert channels[f"/vehicle/{vid}/pose"]["count"] > 0
    for t in sc["targets"]:
        assert schema_of[f"/scene/target/{t.get('id', 1)}"] == "foxglove.SceneUpdate"
    if "/scene/obstacles" in channels:  # obstacles detected: drawn in the scene
        assert schema_of["/scene/obstacles"] == "foxglove.SceneUpdate"
    run_id = json.loads((run.run_dir / "run.json").read_text())["run_id"]
    if f"shoal/{run_id}/events" in channels:  # events exist: they are Foxglove logs too
        assert schema_of["/events"] == "foxglove.Log"
    assert schema_of["/tf"] == "foxglove.FrameTransforms"
    check_stands_alone(seen, run_id, load(run.run_dir / "scenario.toml", features=False))


def test_a_recovered_recording_keeps_the_metadata_and_the_attachment(tmp_path, node_reader):
    write_run(tmp_path, chunk_size=4096)
    data = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "run.mcap").write_bytes(data[: len(data) // 2])  # a crashed recorder's file
    recover(tmp_path)
    seen = read_with_node(node_reader, tmp_path / "run.mcap")
    check_stands_alone(seen, RUN, load(tmp_path / "scenario.toml", features=False))
