"""The interface between the vehicle process and its controllers.

The process loop stays thin: it decodes messages into an `Observation`, calls
`Controller.step(obs)` (pure math, numpy in, numpy out) and encodes the `ControlOutput`.
Controllers are built by `agents.controllers.make_controller` from the resolved scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from agents.still import StillNeighbours

# what a failing controller step raises; the vehicle loop turns it into the safe stop
CONTROLLER_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)


@dataclass
class Neighbour:
    """Latest delivered PathInfo of a neighbour (after loss/latency emulation)."""

    id: int
    t: float  # sim time the neighbour sent it
    t_rx: float  # sim time it was delivered here
    gamma: float
    gamma_dot: float
    pose: np.ndarray  # [x, y, psi]
    u: np.ndarray  # its last command
    extra: dict[str, float] = field(default_factory=dict)


@dataclass
class TargetReport:
    """Latest delivered target report."""

    id: int
    t: float
    t_rx: float
    pose: np.ndarray  # [x, y, psi]
    seq: int


@dataclass
class Observation:
    """Everything a controller may use at one control step."""

    t: float
    dt: float
    tick: int
    pose: np.ndarray  # measured [x, y, psi]
    vel: np.ndarray  # measured [v_f, omega] (unicycle) or [vx, vy] (integrator)
    neighbours: dict[int, Neighbour] = field(default_factory=dict)
    target: TargetReport | None = None
    new_target: bool = False  # a target report was delivered since the previous step
    obstacles: dict[int, np.ndarray] = field(default_factory=dict)  # id -> 4x2 corners
    new_obstacles: bool = False
    priorities: dict[int, int] = field(default_factory=dict)
    # when each neighbour is known not to move (its agent is gone; agents/still.py)
    still: StillNeighbours | None = None


@dataclass
class QPReport:
    """What a QP controller reports each step (summary.json 'qp', diagnostics)."""

    status: str  # "solved", "infeasible", "fallback", "bypass"
    solve_us: float
    active: list[int] = field(default_factory=list)  # neighbour/obstacle ids of active rows
    active_gamma: list[int] = field(default_factory=list)
    fallback: bool = False


@dataclass
class ControlOutput:
    u: np.ndarray  # [v_f, omega] or [ux, uy]
    gamma: float
    gamma_dot: float
    values: dict[str, float] = field(default_factory=dict)  # diagnostics, e.g. path_error
    qp: QPReport | None = None
    path_extra: dict[str, float] = field(default_factory=dict)  # sent to neighbours


class Controller(Protocol):
    """A vehicle controller. `step` must return finite numbers; on failure it returns its
    documented fallback and says so in `qp`.

    Traits the vehicle loop reads: `coordinated`, the path variable follows a consensus with the
    neighbours' (it is re-initialised from theirs after a restart); `resync`, the controller has
    a path variable `gamma` that a restarted process re-initialises (docs/faults.md)."""

    coordinated: bool
    resync: bool

    def step(self, obs: Observation) -> ControlOutput: ...


@runtime_checkable
class OwnResync(Protocol):
    """A controller with its own restart rule (docs/faults.md, "Restarted agent"): the vehicle
    loop calls `resync_gamma` instead of its default (the consensus for coordinated controllers,
    the closest point of the own path otherwise). `consensus` is the neighbours' consensus
    gamma for coordinated controllers (never None then), None otherwise. Returns the gamma to
    start from, or None to hold still and retry at the next step."""

    def resync_gamma(self, obs: Observation, consensus: float | None) -> float | None: ...
