"""Ch. 5 CLF controllers in the real fleet (scenarios/integrator_obstacles.toml): three integrator
vehicles, each above a copy of the thesis' circular obstacle, as separate agent processes over
Zenoh. The nominal CLF-CBF QP stops where the equilibrium finder says it will; the adaptive and
rotating CLFs go around the obstacle to the goal."""

import numpy as np
import pytest
from fleet import SCENARIOS, run_fleet

from agents.controllers import make_controller
from shoal.equilibria.analysis import analyse
from shoal.scenario import load

pytestmark = pytest.mark.e2e

SCENARIO = SCENARIOS / "integrator_obstacles.toml"


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    run = run_fleet(tmp_path_factory.mktemp("clf") / "run", str(SCENARIO), timeout=300)
    assert run.proc.returncode == 0, run.proc.stderr
    world = np.load(run.run_dir / "series" / "world.npz")
    poses = world["pose"].reshape(len(world["t"]), -1, 3)[:, :, :2]
    return load(SCENARIO, features=False), poses


def vehicle(scenario, vid):
    i, v = next((i, v) for i, v in enumerate(scenario["vehicles"]) if v["id"] == vid)
    return v, v["params"]["obstacles"][0], np.array(v["goals"][0]), i


def barrier(traj, ob):
    """h = 0.5 |x - c|^2 / r^2 - 0.5 from the world's own poses (not the agent's report)."""
    r = ob["axes"][0]
    return 0.5 * np.sum((traj - np.array(ob["center"])) ** 2, axis=1) / r**2 - 0.5


def test_nominal_qp_is_trapped_at_the_equilibrium_listed_stable(fleet):
    scenario, poses = fleet
    v, ob, goal, i = vehicle(scenario, 2)
    assert v["controller"] == "clf_nominal"
    problem = make_controller(v, scenario, f"vehicles[{i}]").problem
    points = [p for cbf in analyse(problem).cbfs for p in cbf.points]
    stable = [p.x for p in points if p.stable]
    unstable = [p.x for p in points if not p.stable]
    assert len(stable) == 1 and unstable  # (0, 4.5) stable, (+-1.37, 3.6) unstable (thesis)
    final = poses[-1, i]
    assert np.linalg.norm(final - stable[0]) < 1e-2
    assert min(np.linalg.norm(final - u) for u in unstable) > 1.0
    assert np.linalg.norm(final - goal) > 4.0
    assert barrier(poses[:, i], ob).min() >= -1e-6


@pytest.mark.parametrize("vid,controller,tol", [(1, "clf_adaptive", 1e-2),
                                                (3, "clf_rotating", 0.2)])
def test_compatible_and_rotating_clfs_reach_the_goal_safely(fleet, vid, controller, tol):
    scenario, poses = fleet
    v, ob, goal, i = vehicle(scenario, vid)
    assert v["controller"] == controller
    start = np.array(v["start"][:2])
    assert np.allclose(start - goal, scenario["vehicles"][1]["start"][:2]
                       - np.array(scenario["vehicles"][1]["goals"][0]))  # same start as nominal
    assert np.linalg.norm(poses[-1, i] - goal) < tol
    assert barrier(poses[:, i], ob).min() >= -1e-6


INFEASIBLE_ROTATING = """
name = "rotating_infeasible"
[run]
duration = 1.0
control_rate = 10.0
physics_rate = 50.0
[controller]
eps = 5.0
[[vehicles]]
id = 1
model = "integrator"
controller = "clf_rotating"
start = [0.3, 3.0]
goals = [[0.0, 0.0]]
params = { obstacles = [{ center = [0.0, 3.0], axes = [1.5, 1.5] }] }
"""


def test_a_failed_rotating_qp_is_counted_in_the_summary_and_the_vehicle_stops(tmp_path):
    """Started inside its obstacle with V_r = 0.5 |x|^2 and eps = 5, the rotating CLF's QP has
    no solution at any step (tests/test_equilibria_controllers.py): every step is reported
    infeasible and applies the safe command u = 0."""
    path = tmp_path / "rot.toml"
    path.write_text(INFEASIBLE_ROTATING)
    run = run_fleet(tmp_path / "run", str(path), timeout=300)
    assert run.proc.returncode == 0, run.proc.stderr
    qp = run.summary["qp"]
    assert qp["solves"] > 0 and qp["infeasible"] == qp["fallbacks"] == qp["solves"]
    world = np.load(run.run_dir / "series" / "world.npz")
    assert np.allclose(world["pose"][:, :2], [0.3, 3.0])
