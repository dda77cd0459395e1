"""Scenario files (TOML): load, apply `--set key=value`, fill defaults, validate, write back.

Every key is documented in docs/scenarios.md. A bad file raises ScenarioError naming the file,
the key and the reason. Feature code validates its own tables (controller params, faults, ...)
and raises ScenarioError with the key it read.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from shoal import shipped
from shoal.defaults import DEFAULT_CONTROLLER, SECTIONS
from shoal.errors import ScenarioError

# `shoal run` without a scenario: the shipped scenarios/default.toml (package data)
DEFAULT_SCENARIO = shipped.shipped(shipped.SCENARIOS, "default")

KEY_CHUNK_FORBIDDEN = set("/*$?#")  # Zenoh key expressions: a chunk holds none of these
TOP_LEVEL: dict[str, Any] = {"name": "", "description": "", "priorities": True}
LISTS = ("vehicles", "targets", "obstacles", "lanes", "faults")
FREE_FORM = ("controller",)
VEHICLE_KEYS = {"id", "model", "type", "start", "controller", "params", "path", "sysid",
                "gamma0", "goals", "name", "priority", "exit"}


def parse_set(item: str) -> tuple[list[str], Any]:
    """'a.b.c=value' -> (['a','b','c'], value parsed as a TOML value, else a string)."""
    if "=" not in item:
        raise ScenarioError(item, "--set takes key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(item, "--set needs a key before '='")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_set(data: dict[str, Any], item: str) -> None:
    parts, value = parse_set(item)
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            node = _list_item(node, part, ".".join(parts[: i + 1]))
        else:
            node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):
                raise ScenarioError(".".join(parts[: i + 1]), "is not a table")
    last = parts[-1]
    if isinstance(node, list):
        idx = _index(node, last, ".".join(parts))
        node[idx] = value
    else:
        node[last] = value


def _index(lst: list, part: str, key: str) -> int:
    try:
        idx = int(part)
    except ValueError:
        raise ScenarioError(key, "list items are addressed by number (vehicles.0....)") from None
    if not 0 <= idx < len(lst):
        raise ScenarioError(key, f"index {idx} out of range (0..{len(lst) - 1})")
    return idx


def _list_item(lst: list, part: str, key: str) -> Any:
    return lst[_index(lst, part, key)]


def _check_type(key: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ScenarioError(key, f"expected true or false, got {value!r}")
    elif isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(key, f"expected a number, got {value!r}")
        if isinstance(default, float):
            value = float(value)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ScenarioError(key, f"expected a string, got {value!r}")
    elif isinstance(default, list):
        if not isinstance(value, list) or (default and len(value) != len(default)):
            raise ScenarioError(key, f"expected a list like {default!r}, got {value!r}")
        if default and all(isinstance(d, (int, float)) for d in default):
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ScenarioError(key, f"expected numbers, got {value!r}")
    return value


def _check_finite(node: Any, key: str) -> None:
    """Every number of a scenario is finite (TOML allows nan and inf; no key means them)."""
    if isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(key or "(top)", f"expected a finite number, got {node!r}")
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{key}.{k}" if key else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, f"{key}.{i}")


def resolve(data: dict[str, Any], name: str) -> dict[str, Any]:
    """Fill defaults and validate the generic structure. Returns a new dict."""
    out = copy.deepcopy(data)
    for key in out:
        if key not in SECTIONS and key not in TOP_LEVEL and key not in LISTS \
                and key not in FREE_FORM:
            raise ScenarioError(key, "unknown key")
    for key, default in TOP_LEVEL.items():
        out[key] = _check_type(key, out.get(key, default), default)
    if not out["name"]:
        out["name"] = name
    _check_finite(out, "")
    bad = sorted(set(out["name"]) & KEY_CHUNK_FORBIDDEN)
    if bad or not out["name"].isprintable() or any(c.isspace() for c in out["name"]):
        raise ScenarioError("name", f"{out['name']!r} is not usable in a Zenoh key (every run's "
                            "keys start shoal/<name>-...): use letters, digits, '-', '_' or '.'"
                            + (f"; not {' '.join(bad)}" if bad else ""))
    for section, defaults in SECTIONS.items():
        table = out.get(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(section, "expected a table")
        for key in table:
            if key not in defaults:
                raise ScenarioError(f"{section}.{key}", "unknown key")
        out[section] = {k: _check_type(f"{section}.{k}", table.get(k, d), d)
                        for k, d in defaults.items()}
    for lst in LISTS:
        value = out.get(lst, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ScenarioError(lst, "expected an array of tables ([[...]])")
        out[lst] = value
    if not isinstance(out.get("controller", {}), dict):
        raise ScenarioError("controller", "expected a table")
    out.setdefault("controller", {})
    _check_run(out["run"])
    _check_vehicles(out["vehicles"], out)
    return out


def _check_run(run: dict[str, Any]) -> None:
    if run["mode"] not in ("lockstep", "realtime"):
        raise ScenarioError("run.mode", f"expected 'lockstep' or 'realtime', got {run['mode']!r}")
    for k in ("duration", "control_rate", "physics_rate", "lockstep_timeout"):
        if not run[k] > 0:
            raise ScenarioError(f"run.{k}", "must be positive")
    ratio = run["physics_rate"] / run["control_rate"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ScenarioError("run.physics_rate", "must be an integer multiple of run.control_rate")
    if not 0 <= run["steady_fraction"] < 1:
        raise ScenarioError("run.steady_fraction", "must be in [0, 1)")
    prio = run["realtime_priority"]
    if isinstance(prio, bool) or not isinstance(prio, int) or not 0 <= prio <= 98:
        raise ScenarioError("run.realtime_priority", "expected an integer in 0..98 (the world "
                            f"takes one more), got {prio!r}")


def _check_vehicles(vehicles: list[dict[str, Any]], scenario: dict[str, Any]) -> None:
    if not vehicles:
        raise ScenarioError("vehicles", "at least one [[vehicles]] table is needed")
    seen: set[int] = set()
    for i, v in enumerate(vehicles):
        key = f"vehicles[{i}]"
        for k in v:
            if k not in VEHICLE_KEYS:
                raise ScenarioError(f"{key}.{k}", "unknown key")
        vid = v.get("id", i + 1)
        if isinstance(vid, bool) or not isinstance(vid, int) or not 1 <= vid <= 65535:
            raise ScenarioError(f"{key}.id", f"expected an integer in 1..65535, got {vid!r}")
        if vid in seen:
            raise ScenarioError(f"{key}.id", f"duplicate vehicle id {vid}")
        seen.add(vid)
        v["id"] = vid
        v.setdefault("model", "unicycle")
        if v["model"] not in ("unicycle", "integrator"):
            raise ScenarioError(f"{key}.model", "expected 'unicycle' or 'integrator'")
        v.setdefault("type", "auv")
        if v["type"] not in ("auv", "vessel", "road"):
            raise ScenarioError(f"{key}.type", "expected 'auv', 'vessel' or 'road'")
        start = v.get("start")
        if not isinstance(start, list) or len(start) not in (2, 3) or not all(
                isinstance(s, (int, float)) and not isinstance(s, bool) for s in start):
            raise ScenarioError(f"{key}.start", "expected [x, y] or [x, y, heading]")
        v["start"] = [float(s) for s in start] + ([0.0] if len(start) == 2 else [])
        v.setdefault("controller", scenario["controller"].get("name", DEFAULT_CONTROLLER))
        v.setdefault("sysid", vid)
        if not isinstance(v.get("path", {}), dict):
            raise ScenarioError(f"{key}.path", "expected a table")
        if not isinstance(v.get("params", {}), dict):
            raise ScenarioError(f"{key}.params", "expected a table")


def load(path: str | Path, sets: list[str] | None = None, features: bool = True) -> dict[str, Any]:
    """Read, override, resolve and validate a scenario file. Errors name the file.
    `features=False` skips building the controllers (processes load an already checked file).
    A bare name that is not a file, such as `cpf_star`, reads the shipped scenario."""
    arg, path = path, shipped.find(path, shipped.SCENARIOS)
    try:
        text = path.read_text()
    except OSError as exc:
        hint = shipped.not_found_hint(arg, shipped.SCENARIOS, "scenario") \
            if isinstance(exc, FileNotFoundError) else ""
        raise ScenarioError("(file)", f"cannot read: {exc.strerror}{hint}", str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("(syntax)", str(exc), str(path)) from None
    try:
        for item in sets or []:
            apply_set(data, item)
        scenario = resolve(data, path.stem)
        if features:
            validate_features(scenario)
    except ScenarioError as exc:
        raise exc.in_file(str(path)) from None
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        # a value of a type no check above expected (found by tests/test_fuzz_files.py): one
        # line all the same, without the key the specific checks would name
        raise ScenarioError("(a value)", f"unusable: {type(exc).__name__}: {exc}",
                            str(path)) from None
    return scenario


def validate_features(scenario: dict[str, Any]) -> None:
    """Build every vehicle's controller once, so a bad parameter fails before any process starts."""
    from agents.controllers import make_controller
    from shoal.fleet.faults import faults_from_scenario
    from shoal.net import links_from_scenario
    from simworld.perception import obstacles_from_scenario
    from simworld.target import target_from_table
    from supervisor.priority import desired_priorities

    desired_priorities(scenario)
    links_from_scenario(scenario)
    faults_from_scenario(scenario)
    obstacles_from_scenario(scenario)
    for i, t in enumerate(scenario["targets"]):
        target_from_table(t, f"targets[{i}]")
    for i, v in enumerate(scenario["vehicles"]):
        make_controller(v, scenario, f"vehicles[{i}]")


def dump(scenario: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(tomli_w.dumps(scenario))


def vehicle_ids(scenario: dict[str, Any]) -> list[int]:
    return [v["id"] for v in scenario["vehicles"]]
