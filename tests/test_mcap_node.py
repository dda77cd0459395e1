"""A recording with the Foxglove channels, read by an independent MCAP implementation
(npm @mcap/core in Node.js, which also checks the CRCs): channels, schemas and counts must be
what Shoal wrote."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from synthetic_run import RUN, write_run

from shoal.foxglove import SCHEMAS

NODE_DIR = Path(__file__).parent / "node"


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

    first_map = channels["/scene/map"]["first"]["entities"][0]
    assert len(first_map["lines"]) == 4  # 3 paths and 1 lane limit
    vehicle = channels["/scene/vehicle/1"]["first"]["entities"][0]
    assert len(vehicle["arrows"]) == 1 and vehicle["lines"][0]["type"] == 1  # barrier loop
    assert channels["/events"]["first"]["message"] == "run started"
