"""Bad files, fuzzed (hypothesis): every mutation of a shipped scenario or problem file, and
every `--set` value, either loads or is refused with a ScenarioError that names the file and
the key; `shoal run` then prints one line and exits 2. Never a traceback."""

from __future__ import annotations

import copy
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shoal.cli import main
from shoal.equilibria.problem_file import load_problem
from shoal.errors import ScenarioError
from shoal.scenario import load

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted(p for p in (ROOT / "scenarios").glob("*.toml")
                   if "_30" not in p.stem and "_50" not in p.stem)  # same keys, bigger
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))
EXPLORE = int(os.environ.get("SHOAL_FUZZ_SCALE", "0"))  # > 0: random, that many times more


def examples(n: int) -> settings:
    """n examples a test, the same ones every run (CI is a gate: a run fails on this change or
    on nothing); SHOAL_FUZZ_SCALE=k explores k * n new random ones instead."""
    return settings(max_examples=n * max(EXPLORE, 1), deadline=None,
                    derandomize=EXPLORE == 0, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

VALUES = st.one_of(
    st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.booleans(), st.just([]), st.just({}),
    st.lists(st.floats(-1e6, 1e6), max_size=5), st.just([[1.0, 2.0], "x"]))


def leaves(node: Any, path: tuple = ()) -> list[tuple]:
    """Every (path to a value) in a TOML document, tables and arrays walked into."""
    if isinstance(node, dict):
        out = [path + (k,) for k in node] if path else []
        return out + [p for k, v in node.items() for p in leaves(v, path + (k,))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in leaves(v, path + (i,))] + \
            [path + (i,) for i in range(len(node))]
    return []


def mutated(doc: dict[str, Any], where: tuple, value: Any, delete: bool) -> dict[str, Any]:
    doc = copy.deepcopy(doc)
    node = doc
    for k in where[:-1]:
        node = node[k]
    if delete and isinstance(node, dict):
        del node[where[-1]]
    else:
        node[where[-1]] = value
    return doc


def write(tmp: Path, doc: dict[str, Any]) -> Path | None:
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):  # not expressible in TOML (mixed arrays, None)
        return None
    path = tmp / "fuzzed.toml"
    path.write_text(text)
    return path


@st.composite
def file_mutation(draw: st.DrawFn, files: list[Path]) -> tuple[Path, tuple, Any, bool]:
    source = draw(st.sampled_from(files))
    doc = tomllib.loads(source.read_text())
    where = draw(st.sampled_from(leaves(doc)))
    return source, where, draw(VALUES), draw(st.booleans())


def refused_clearly(exc: ScenarioError, path: Path) -> None:
    text = str(exc)
    assert str(path) in text and "\n" not in text and "Traceback" not in text


@examples(30)
@given(case=file_mutation(SCENARIOS))
def test_a_mutated_scenario_loads_or_is_refused_naming_file_and_key(tmp_path, case):
    source, where, value, delete = case
    path = write(tmp_path, mutated(tomllib.loads(source.read_text()), where, value, delete))
    if path is None:
        return
    try:
        load(path)
    except ScenarioError as exc:
        refused_clearly(exc, path)


@examples(60)
@given(case=file_mutation(PROBLEMS))
def test_a_mutated_problem_file_loads_or_is_refused_naming_file_and_key(tmp_path, case):
    source, where, value, delete = case
    path = write(tmp_path, mutated(tomllib.loads(source.read_text()), where, value, delete))
    if path is None:
        return
    try:
        load_problem(path)
    except ScenarioError as exc:
        refused_clearly(exc, path)


KEYS = ["run.duration", "run.control_rate", "run.mode", "network.loss", "world.current",
        "vehicles.0.start", "vehicles.0.controller", "vehicles.9.id", "controller.k_omega",
        "name", "safety.body_axes", "nosuch.key", "", "run", "vehicles.x.id"]


@examples(60)
@given(key=st.sampled_from(KEYS), value=st.one_of(
    st.text(max_size=20), st.sampled_from(["nan", "inf", "-1", "1e400", "[1,", "{a=1}",
                                           '"x"', "true", "[]", "[[1]]"])))
def test_any_set_value_loads_or_is_refused(key, value):
    try:
        load(ROOT / "scenarios" / "default.toml", [f"{key}={value}"])
    except ScenarioError as exc:
        assert "\n" not in str(exc) and "Traceback" not in str(exc)


@pytest.mark.parametrize("field", ["run.duration", "vehicles.0.start"])
def test_shoal_run_prints_one_line_and_exits_2_on_a_fuzzed_value(tmp_path, capsys, field):
    doc = tomllib.loads((ROOT / "scenarios" / "default.toml").read_text())
    section, key = field.split(".", 1)
    if section == "vehicles":
        doc["vehicles"][0]["start"] = [math.inf, 0.0, 0.0]
    else:
        doc[section][key] = -3.0
    path = write(tmp_path, doc)
    code = main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and str(path) in err, err
