"""Reading a recording into arrays, `shoal plot` and `shoal report` on a recorded run."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest
from synthetic_run import pose, write_run

from shoal.cli import main
from shoal.results.recording import load_recording

ALL = {"trajectories", "path_error", "controls", "path_variables", "consensus", "barriers",
       "disturbance"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    write_run(d)
    return d


def test_recording_arrays_hold_what_was_published(run_dir):
    rec = load_recording(run_dir)
    assert rec.vehicle_ids() == [1, 2, 3] and not rec.truncated and rec.decode_errors == 0
    s = rec.states[1]
    assert s.t.shape == (61,)
    assert (s.x[-1], s.y[-1], s.psi[-1]) == pytest.approx(tuple(pose(1, 6.0)))
    c = rec.commands[2]
    assert c.t[-1] == pytest.approx(6.0) and c.u[-1, 0] == pytest.approx(1.5)
    assert rec.diagnostics[3].values["path_error"][0] == pytest.approx(3.0)
    assert rec.targets[1].x[-1] == pytest.approx(26.0)
    assert [e.text for e in rec.events] == ["run started", "QP infeasible, fallback"]


def test_an_unfinished_recording_is_read_up_to_its_last_chunk(tmp_path):
    write_run(tmp_path, chunk_size=4096)
    data = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "run.mcap").write_bytes(data[: len(data) // 2])
    rec = load_recording(tmp_path)
    assert rec.truncated
    assert 0 < len(rec.states[1].t) < 61
    assert np.all(np.diff(rec.states[1].t) > 0)


def test_plot_writes_every_figure_whose_data_exist(run_dir, capsys):
    assert main(["plot", str(run_dir)]) == 0
    assert {p.stem for p in (run_dir / "plots").glob("*.png")} == ALL
    assert all((run_dir / "plots" / f"{n}.png").stat().st_size > 10_000 for n in ALL)


def test_plot_skips_figures_without_data(tmp_path):
    write_run(tmp_path, values=("path_error",))
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "figs")]) == 0
    assert {p.stem for p in (tmp_path / "figs").glob("*.png")} == {
        "trajectories", "path_error", "controls", "path_variables"}  # gamma from PathInfo


def vehicle_rows(page: str) -> dict[str, list[str]]:
    """vehicle id -> the cells of its row in the report's per-vehicle table."""
    table = page.split("<tr><th>vehicle</th>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr><th>([^<]*)</th>(.*?)</tr>", table)
    return {vid: re.findall(r"<td>([^<]*)</td>", cells) for vid, cells in rows}


def test_report_is_one_file_with_every_vehicle_metric_and_figure(run_dir):
    assert main(["report", str(run_dir)]) == 0
    page = (run_dir / "report.html").read_text()
    images = re.findall(r'<img src="data:image/png;base64,([^"]+)" alt="([^"]+)">', page)
    assert {alt for _, alt in images} == ALL and "plots/" not in page  # nothing to fetch
    assert all(base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n" for data, _ in images)
    header = page.split("<tr><th>vehicle</th>", 1)[1].split("</tr>", 1)[0]
    assert re.findall(r"<th>([^<]*)</th>", header) == [
        "path_error_final", "path_error_steady_mean", "path_error_max", "chattering.v"]
    rows = vehicle_rows(page)
    assert sorted(rows) == ["1", "2", "3"]  # summary["vehicles"] is a list of rows with an id
    assert rows["2"] == ["0.02", "0.1", "1", "0.002"]
    assert "QP infeasible, fallback" in page


def test_plot_of_a_directory_without_recording_is_one_line_error(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"shoal plot: {tmp_path / 'run.mcap'}: no recording"
