"""Scenarios and problem files found by name (shoal/shipped.py): `shoal run cpf_star` and
`shoal analyze integrator` read the shipped files from any folder; a file that exists wins."""

from __future__ import annotations

import json

import pytest
from fleet import ROOT

from shoal import scenario, shipped
from shoal.cli import main
from shoal.equilibria.problem_file import load_problem
from shoal.errors import ScenarioError, ShoalError


def test_every_scenario_and_problem_file_is_shipped_by_its_name():
    assert shipped.names(shipped.SCENARIOS) == sorted(
        p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    assert shipped.names(shipped.PROBLEMS) == sorted(
        p.stem for p in (ROOT / "problems").glob("*.toml"))


def test_a_scenario_name_reads_the_shipped_file_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    want = scenario.load(ROOT / "scenarios" / "cpf_star.toml")
    assert scenario.load("cpf_star") == want
    assert scenario.load("cpf_star.toml") == want
    assert scenario.DEFAULT_SCENARIO.read_text() == \
        (ROOT / "scenarios" / "default.toml").read_text()


def test_a_file_that_exists_wins_over_the_shipped_one(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (ROOT / "scenarios" / "default.toml").read_text()
    (tmp_path / "default.toml").write_text(text + "\n[world]\ncurrent = [0.25, 0.0]\n")
    assert scenario.load("default.toml")["world"]["current"] == [0.25, 0.0]


def test_an_unknown_name_lists_the_shipped_ones_and_a_missing_path_does_not(tmp_path,
                                                                            monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as exc:
        scenario.load("cpf_stra")
    assert "cannot read: No such file or directory (nor a shipped scenario of that name; " \
        "shipped: " in str(exc.value)
    assert "cpf_star" in str(exc.value) and "default" in str(exc.value)
    with pytest.raises(ScenarioError) as exc:
        scenario.load("somewhere/cpf_star.toml")
    assert str(exc.value) == \
        "somewhere/cpf_star.toml: (file): cannot read: No such file or directory"
    with pytest.raises(ScenarioError) as exc:
        load_problem("integrater")
    assert "not found (nor a shipped problem of that name; shipped: " in str(exc.value)
    assert "integrator" in str(exc.value)


def test_shoal_analyze_by_name_is_shoal_analyze_of_the_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["analyze", "integrator", "--json"]) == 0
    by_name = json.loads(capsys.readouterr().out)
    assert main(["analyze", str(ROOT / "problems" / "integrator.toml"), "--json"]) == 0
    assert by_name == json.loads(capsys.readouterr().out)
    assert by_name["cbfs"][0]["q0"] == pytest.approx(4.0)


def test_shoal_run_with_an_unknown_name_fails_with_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "nope", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "shoal run: nope: (file): cannot read: No such file or directory (nor a shipped scenario "
        "of that name; shipped: ")
    assert not (tmp_path / "runs").exists()  # refused before any run directory


def test_an_install_without_the_packages_says_to_install_again(monkeypatch):
    """An editable install made before scenarios/ and problems/ were packages has no finder
    for them: one line saying what to do, not an import traceback."""
    def missing(package):
        raise ModuleNotFoundError(f"No module named {package!r}", name=package)

    monkeypatch.setattr(shipped.resources, "files", missing)
    with pytest.raises(ShoalError, match=r"^the package shoal.scenarios is not installed: "
                                         r"install Shoal again \(in a source tree: pip install "
                                         r"-e \.\)$"):
        shipped.names(shipped.SCENARIOS)
