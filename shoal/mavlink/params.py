"""A system's parameters for a ground station: a small, read-only, honest set. Pure.

Every system: SYSID_THISMAV (its MAVLink system id) and SHOAL_ID (its vehicle or target id in
the fleet's key space). A vehicle also gets its controller's numeric parameters from the
scenario (`[controller]` with the vehicle's `params` over it, docs/scenarios.md), grouped under
the controller's name: `<NAME>_<KEY>` with NAME the controller name upper-cased without '-'
and '_' (at most 8 characters) and a list's items numbered from 1 (`PF_KP_1`). A ground station
groups parameters by the text before the first '_', so the group is the controller. Names
longer than the 16 characters of PARAM_VALUE.param_id are left out. All values are REAL32 (the
ArduPilot convention: integers sent as their float value). Setting a parameter is refused by
answering its current value (the MAVLink parameter protocol).
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink import mavutil

from shoal.defaults import DEFAULT_CONTROLLER
from shoal.mavlink.systems import System

mav = mavutil.mavlink

PARAM_ID_LEN = 16
GROUP_LEN = 8


def controller_of(scenario: dict[str, Any], vehicle: dict[str, Any]) -> tuple[str, dict]:
    """(controller name, its parameters) of one vehicle table of the scenario."""
    defaults = dict(scenario.get("controller", {}))
    name = str(vehicle.get("controller", defaults.pop("name", DEFAULT_CONTROLLER)))
    defaults.pop("name", None)
    return name, {**defaults, **dict(vehicle.get("params", {}))}


def _numbers(key: str, value: Any) -> list[tuple[str, float]]:
    """(suffix, value) of a numeric scalar or a list of numbers; nothing for anything else."""
    if isinstance(value, bool):
        return [(key, float(value))]
    if isinstance(value, int | float):
        return [(key, float(value))] if math.isfinite(value) else []
    if isinstance(value, list) and value and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value):
        return [(f"{key}_{i}", float(v)) for i, v in enumerate(value, start=1)]
    return []


def parameters(system: System, scenario: dict[str, Any]) -> list[tuple[str, float]]:
    """The (param_id, value) list of one system, in a fixed order (the param_index)."""
    out = [("SYSID_THISMAV", float(system.sysid)), ("SHOAL_ID", float(system.ident))]
    if system.kind != "vehicle":
        return out
    tables = [v for v in scenario.get("vehicles", [])
              if int(v.get("id", 0)) == system.ident] or [{}]
    name, params = controller_of(scenario, tables[0])
    group = "".join(c for c in name.upper() if c.isalnum())[:GROUP_LEN]
    seen = {pid for pid, _ in out}
    for key in sorted(params):
        for suffix, value in _numbers(key.upper(), params[key]):
            pid = f"{group}_{suffix}"
            if len(pid) <= PARAM_ID_LEN and pid not in seen:
                seen.add(pid)
                out.append((pid, value))
    return out


def param_value(params: list[tuple[str, float]], index: int) -> mav.MAVLink_message:
    pid, value = params[index]
    return mav.MAVLink_param_value_message(pid.encode(), value, mav.MAV_PARAM_TYPE_REAL32,
                                           len(params), index)


def _param_id(raw: Any) -> str:
    text = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\0", 1)[0]


def answer_param(params: list[tuple[str, float]], msg: Any) -> list[mav.MAVLink_message]:
    """PARAM_VALUE replies to PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET."""
    kind = msg.get_type()
    if kind == "PARAM_REQUEST_LIST":
        return [param_value(params, i) for i in range(len(params))]
    if kind == "PARAM_REQUEST_READ" and 0 <= msg.param_index < len(params):
        return [param_value(params, msg.param_index)]
    if kind in ("PARAM_REQUEST_READ", "PARAM_SET"):  # by name; a set is refused
        wanted = _param_id(msg.param_id)
        return [param_value(params, i) for i, (pid, _) in enumerate(params) if pid == wanted]
    return []
