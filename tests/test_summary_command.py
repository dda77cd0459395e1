"""`shoal summary RUN_DIR` (what compose.yaml's `summary` service runs): the summary.json of a
fleet from the files its processes left, the same as `shoal run`'s apart from what only the
launcher knows (its wall time, the processes and their exit codes)."""

from __future__ import annotations

import json
import subprocess

import pytest
from fleet import ROOT, run_fleet, shoal_cmd

pytestmark = pytest.mark.e2e


def summary_of(run_dir, *args: str) -> dict:
    r = subprocess.run(shoal_cmd("summary", str(run_dir), *args), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == f"summary: {run_dir / 'summary.json'}"
    return json.loads((run_dir / "summary.json").read_text())


def test_shoal_summary_rebuilds_the_summary_of_shoal_run(tmp_path):
    out = tmp_path / "run"
    run = run_fleet(out, "--duration", "2")
    assert run.proc.returncode == 0, run.proc.stderr
    launcher = run.summary
    (out / "summary.json").unlink()

    rebuilt = summary_of(out)
    assert rebuilt["wall_time_s"] is None and launcher["wall_time_s"] > 0
    assert rebuilt["processes"] == [] and len(launcher["processes"]) == 6
    only_launcher = {"wall_time_s", "processes"}
    assert {k: v for k, v in rebuilt.items() if k not in only_launcher} == \
        {k: launcher[k] for k in rebuilt if k not in only_launcher}
    assert rebuilt["vehicles"] and all(v["path_error_final"] is not None
                                       for v in rebuilt["vehicles"])

    # compose gives every service the scenario file itself, not the launcher's resolved copy
    (out / "scenario.toml").unlink()
    composed = summary_of(out, "--scenario", str(ROOT / "scenarios" / "default.toml"))
    assert composed == rebuilt


def test_shoal_summary_of_a_folder_that_is_no_run_is_one_line(tmp_path):
    r = subprocess.run(shoal_cmd("summary", str(tmp_path)), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1
    assert r.stderr.strip() == (f"shoal summary: {tmp_path}: no stats/ folder: not a run "
                                "directory, or no process of the run has ended yet")
    assert not (tmp_path / "summary.json").exists()
