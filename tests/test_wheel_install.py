"""`pip install .` (not editable) into a fresh venv, then `shoal run` from an empty folder.

What a new user does after cloning: the scenarios and problem files must come from the installed
package data, and the `shoal` that runs must be the installed one, not this source tree nor its
editable install. The source is copied as a fresh clone has it (git's tracked files, with their
content in the work tree) and installed with the fresh venv's own pip (a real wheel build, with
build isolation, as `pip install .` does).

Shoal's runtime dependencies are not installed a second time (numpy, scipy, matplotlib, zenoh,
...: a full `pip install .` took 94 s on this 2-core machine at load 30, the same from the
pip cache): after the install, one .pth line adds this venv's site-packages to the fresh venv's
path. A folder added by a .pth line is not a site dir, so its own .pth files (among them the
finder of the editable install of this tree) are not processed, and it holds no Shoal code: a
file missing from the wheel fails the run instead of being found in the source tree. The
imported `shoal` is checked to lie in the fresh venv. SHOAL_WHEEL_DEPS=1 installs the
dependencies for real instead (as a user would, slower).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest
from fleet import ROOT, reap

from shoal.scenario import load

pytestmark = pytest.mark.e2e

FULL_DEPS = os.environ.get("SHOAL_WHEEL_DEPS") == "1"
DURATION = 2.0


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True,
                             check=True, timeout=60).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no fresh clone to install from")
    return [f for f in out.decode().split("\0") if f]


def clean_env() -> dict[str, str]:
    """The environment without a path that could reach the source tree."""
    return {k: v for k, v in os.environ.items()
            if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src, venv = tmp / "src", tmp / "venv"
    for f in tracked_files():
        if (ROOT / f).is_file():  # a tracked file deleted in the work tree is not copied
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    timings = {}
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    timings["venv_s"] = time.monotonic() - t0
    py = venv / "bin" / "python"
    t0 = time.monotonic()
    pip = [str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    r = subprocess.run([*pip, *([] if FULL_DEPS else ["--no-deps"]), "."], cwd=src,
                       capture_output=True, text=True, env=clean_env(), timeout=900)
    assert r.returncode == 0, r.stderr
    timings["pip_install_s"] = time.monotonic() - t0
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"], check=True,
                               capture_output=True, text=True, timeout=60).stdout.strip())
    if not FULL_DEPS:  # after the install: pip never sees this tree's editable install
        paths = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
        (site / "zz_shoal_test_dependencies.pth").write_text("".join(f"{p}\n" for p in paths))
    print(f"\nwheel install: {timings} (full dependencies: {FULL_DEPS})")
    return {"venv": venv, "site": site, "py": py, "shoal": venv / "bin" / "shoal",
            "work": tmp / "work", "timings": timings}


def test_the_installed_shoal_is_imported_with_its_scenarios_and_problems(installed):
    code = ("import json, shoal, shoal.scenarios, shoal.problems, sys; from shoal import shipped;"
            "print(json.dumps({'shoal': shoal.__file__,"
            " 'scenarios': list(shoal.scenarios.__path__),"
            " 'problems': list(shoal.problems.__path__),"
            " 'names': [shipped.names(shipped.SCENARIOS), shipped.names(shipped.PROBLEMS)],"
            " 'editable': [m for m in sys.modules if 'editable' in m]}))")
    installed["work"].mkdir(exist_ok=True)
    r = subprocess.run([str(installed["py"]), "-c", code], cwd=installed["work"],
                       capture_output=True, text=True, env=clean_env(), timeout=120)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    site = installed["site"].resolve()
    assert Path(got["shoal"]).resolve().is_relative_to(site), got["shoal"]
    assert [Path(p).resolve() for p in got["scenarios"]] == [site / "shoal" / "scenarios"]
    assert [Path(p).resolve() for p in got["problems"]] == [site / "shoal" / "problems"]
    assert got["editable"] == []
    assert got["names"] == [sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml")),
                            sorted(p.stem for p in (ROOT / "problems").glob("*.toml"))]


def test_shoal_run_without_a_scenario_runs_the_shipped_default(installed):
    work = installed["work"]
    work.mkdir(exist_ok=True)
    out = work / "run"
    proc = subprocess.Popen([str(installed["shoal"]), "run", "--duration", str(DURATION),
                             "--quiet", "--out", str(out)], cwd=work, env=clean_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        reap(proc, out)
        raise
    assert proc.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    default = load(ROOT / "scenarios" / "default.toml")
    assert summary["scenario"] == "default"
    assert summary["sim_time_s"] == pytest.approx(DURATION)
    assert [v["id"] for v in summary["vehicles"]] == [v["id"] for v in default["vehicles"]]
    assert all(p["exit_code"] == 0 for p in summary["processes"]), summary["processes"]
    # the whole fleet ran from the install: its processes are `<the venv's python> -m shoal`
    assert {p["role"] for p in summary["processes"]} == {"world", "agent", "recorder",
                                                          "supervisor"}
    assert f"results: {out}/" in stdout


def test_shoal_analyze_reads_a_shipped_problem_by_name(installed):
    installed["work"].mkdir(exist_ok=True)
    r = subprocess.run([str(installed["shoal"]), "analyze", "integrator", "--json"],
                       cwd=installed["work"], capture_output=True, text=True, env=clean_env(),
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["cbfs"][0]["q0"] == pytest.approx(4.0)
