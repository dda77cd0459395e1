"""Controller parameters declared once: one frozen dataclass per controller whose fields are the
keys of its `[controller]` / vehicle `params` tables (docs/scenarios.md), with their defaults.

A field's default is either a literal, `from_scenario("world.v_max")` (the resolved scenario's
value; its default lives only in shoal.defaults.SECTIONS) or `same_as("other_field")`. Every
value is checked against its default's type and shape (`param`), and against the field's bound
(`positive`, `non_negative`), with the key named in the error.
"""

from __future__ import annotations

from dataclasses import MISSING, field, fields
from typing import Any, TypeVar

import numpy as np

from shoal.checks import number
from shoal.defaults import setting
from shoal.errors import ScenarioError

T = TypeVar("T")


def spec_field(default: Any, check: str | None = None) -> Any:
    """A parameter with a literal default (a list default becomes a float array)."""
    meta = {"check": check} if check else {}
    if isinstance(default, list):
        return field(default_factory=lambda: np.asarray(default, float), metadata=meta)
    return field(default=default, metadata=meta)


def positive(default: Any) -> Any:
    return spec_field(default, "positive")


def non_negative(default: Any) -> Any:
    return spec_field(default, "non_negative")


def from_scenario(path: str, check: str | None = None) -> Any:
    """A parameter whose default is the scenario's `section.key` (e.g. world.v_max)."""
    return field(default=None, metadata={"from": path, **({"check": check} if check else {})})


def optional(check: str | None = None) -> Any:
    """A number the controller derives when the key is absent (None)."""
    return field(default=None, metadata={"optional": True, **({"check": check} if check else {})})


def same_as(name: str, check: str | None = None) -> Any:
    """A parameter whose default is another parameter's value."""
    return field(default=None, metadata={"same_as": name, **({"check": check} if check else {})})


def controller_params(vehicle: dict[str, Any], scenario: dict[str, Any]) -> dict[str, Any]:
    """[controller] defaults overridden by the vehicle's own `params` table."""
    merged = dict(scenario.get("controller", {}))
    merged.update(vehicle.get("params", {}))
    return merged


def read_params(spec: type[T], vehicle: dict[str, Any], scenario: dict[str, Any],
                key: str) -> T:
    """The vehicle's parameters as a `spec` instance; `key` is the vehicle's table in errors."""
    p, pk = controller_params(vehicle, scenario), f"{key}.params"
    values: dict[str, Any] = {}
    for f in fields(spec):  # type: ignore[arg-type]
        if "from" in f.metadata:
            default = setting(scenario, f.metadata["from"])
            default = float(default) if isinstance(default, (int, float)) else default
        elif "same_as" in f.metadata:
            default = values[f.metadata["same_as"]]
        else:
            default = f.default_factory() if f.default is MISSING else f.default  # type: ignore[misc]
        if f.metadata.get("optional"):
            value = number(f"{pk}.{f.name}", p[f.name]) if f.name in p else None
        else:
            value = param(p, f.name, default, pk)
        check = f.metadata.get("check")
        if value is None:
            values[f.name] = value
            continue
        low = np.min(value) if isinstance(value, np.ndarray) else value
        if check == "positive" and not low > 0:
            raise ScenarioError(f"{pk}.{f.name}", "must be positive")
        if check == "non_negative" and not low >= 0:
            raise ScenarioError(f"{pk}.{f.name}", "must be >= 0")
        values[f.name] = value
    return spec(**values)


def param(params: dict[str, Any], name: str, default: Any, key: str) -> Any:
    """Read one value, checking it has the default's type/shape."""
    if name not in params:
        return default
    val = params[name]
    if isinstance(default, bool):
        if not isinstance(val, bool):
            raise ScenarioError(f"{key}.{name}", "expected true or false")
        return val
    if isinstance(default, (int, float)):
        return number(f"{key}.{name}", val)
    if isinstance(default, (list, tuple, np.ndarray)):
        arr = np.asarray(val, dtype=float) if _is_numeric_list(val) else None
        if arr is None or arr.shape != np.shape(default) or not np.all(np.isfinite(arr)):
            raise ScenarioError(f"{key}.{name}", f"expected numbers of shape {np.shape(default)}")
        return arr
    return val


def _is_numeric_list(val: Any) -> bool:
    try:
        np.asarray(val, dtype=float)
        return True
    except (TypeError, ValueError):
        return False
