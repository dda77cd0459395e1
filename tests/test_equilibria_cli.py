"""`shoal analyze` and `shoal simulate` through the real entry point."""

import json
import subprocess
import sys

import pytest


def shoal(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "shoal", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


def test_analyze_json_shape_and_values():
    r = shoal("analyze", "problems/integrator.toml", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == {"cbfs", "interior_equilibria", "warnings"}
    c = d["cbfs"][0]
    assert set(c) == {"index", "boundary_equilibria", "nsd_intervals", "q0", "compatible",
                      "dropped_roots"}
    assert c["compatible"] is False and c["q0"] == pytest.approx(4.0)
    assert c["dropped_roots"] == [] and d["warnings"] == []
    assert c["nsd_intervals"][0][0] == "-inf"
    stable = [e["x"] for e in c["boundary_equilibria"] if e["stable"]]
    assert stable == [pytest.approx([0.0, 4.5], abs=1e-6)]
    for e in c["boundary_equilibria"]:
        assert set(e) == {"lambda", "x", "stable", "stable_thesis", "stable_exact"}


def test_analyze_compatibilize_and_plot(tmp_path):
    out = tmp_path / "a.png"
    r = shoal("analyze", "problems/lti_ex1.toml", "--json", "--compatibilize", "--plot", str(out))
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)["cbfs"][0]
    assert c["compatible"] is False
    assert c["compatible_analysis"]["compatible"] is True
    assert len(c["compatible_hessian"]) == 2
    assert out.stat().st_size > 10_000


def test_analyze_text_output():
    r = shoal("analyze", "problems/driftless_r3.toml")
    assert r.returncode == 0
    assert "8.1293" in r.stdout and "compatible = True" in r.stdout


def _integrator_with_p(tmp_path, p):
    f = tmp_path / "stiff.toml"
    f.write_text(open("problems/integrator.toml").read().replace("p = 1.0", f"p = {p}"))
    return f


def test_a_dropped_root_makes_compatibility_unknown_and_is_a_warning(tmp_path):
    """p = 1e7: the stable top equilibrium of the integrator example has lambda = 6.75e7,
    beyond the root search; it used to vanish and the CBF to read as compatible."""
    f = _integrator_with_p(tmp_path, "1.0e7")
    r = shoal("analyze", str(f), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    c = d["cbfs"][0]
    assert c["compatible"] is None
    assert [e["lambda"] for e in c["dropped_roots"]][0] == pytest.approx(6.75e7)
    assert "beyond the searched range" in c["dropped_roots"][0]["reason"]
    assert any("candidate root(s) of z(lambda) dropped" in w for w in d["warnings"])
    text = shoal("analyze", str(f))
    assert text.returncode == 0
    assert "compatible = unknown (2 candidate root(s) dropped)" in text.stdout
    assert "compatible = True" not in text.stdout
    assert "warning: cbf 0: 2 candidate root(s) of z(lambda) dropped: lambda = 6.75e+07" \
        in text.stdout


@pytest.mark.parametrize("body,key", [
    ("[[cbf]]\nhessian = [[1.0, 2.0], [0.0, 1.0]]\ncenter = [0.0, 3.0]\n", "cbf[0].hessian"),
    ("[[cbf]]\nhessian = [[1.0, 0.0], [0.0, -1.0]]\ncenter = [0.0, 3.0]\n", "cbf[0].hessian"),
    ("[[cbf]]\nhessian = [[1.0, 0.0], [0.0, 1.0]]\ncenter = [0.0, 3.0, 1.0]\n", "cbf[0].center"),
    ("[[cbf]]\nhessian = [[1.0, 0.0], [0.0, 1.0]]\ncenter = [0.0, 0.5]\n", "clf.center"),
])
def test_analyze_bad_input_names_table_and_key(tmp_path, body, key):
    f = tmp_path / "bad.toml"
    f.write_text('[system]\nkind = "driftless"\n[clf]\nhessian = [[6.0, 0.0], [0.0, 1.0]]\n'
                 "center = [0.0, 0.0]\n" + body)
    r = shoal("analyze", str(f))
    assert r.returncode == 2
    assert r.stderr.startswith(f"shoal analyze: {f}: {key}: ")
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_clf_condition_violation_is_a_warning(tmp_path):
    f = tmp_path / "unstable.toml"
    f.write_text('[system]\nkind = "lti"\nA = [[0.0, 1.0], [-1.0, -1.0]]\nB = [[0.0], [1.0]]\n'
                 "[clf]\nhessian = [[1.0, 0.0], [0.0, 1.0]]\ncenter = [0.0, 0.0]\n"
                 "[[cbf]]\nhessian = [[1.0, 0.0], [0.0, 1.0]]\ncenter = [0.0, 3.0]\n")
    r = shoal("analyze", str(f), "--json")
    assert r.returncode == 0, r.stderr
    assert any("Assumption 10" in w for w in json.loads(r.stdout)["warnings"])


def test_simulate_nominal_json_reports_trap():
    r = shoal("simulate", "problems/lti_ex1.toml", "--controller", "nominal", "--x0=-0.5,8",
              "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == {"final_state", "min_barrier", "ended_at"}
    assert d["ended_at"]["stable"] is True and d["min_barrier"] >= -1e-6
    assert d["final_state"] == pytest.approx([-0.986, 5.584], abs=1e-3)


def test_simulate_adaptive_reaches_origin():
    r = shoal("simulate", "problems/lti_ex1.toml", "--controller", "adaptive", "--x0=0.5,8",
              "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["ended_at"] == "origin"


def test_simulate_bad_x0_exit_2():
    r = shoal("simulate", "problems/integrator.toml", "--controller", "nominal", "--x0=0,3")
    assert r.returncode == 2 and "--x0" in r.stderr and "Traceback" not in r.stderr
