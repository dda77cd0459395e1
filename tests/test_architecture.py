"""The tree's architecture, checked: no import cycles, pure math stays pure, every process
package runs with `python -m`."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("shoal", "agents", "simworld", "supervisor", "proto")
# what pure math must never pull in: the bus, the wire format, files of the recording, the
# ground-station protocol, and any process (docs/architecture.md)
FORBIDDEN_LIBS = ("zenoh", "msgpack", "mcap", "pymavlink", "foxglove")
PROCESS_MODULES = ("shoal.runtime", "shoal.fleet", "shoal.recorder", "shoal.foxglove",
                   "shoal.mavlink", "shoal.router", "shoal.commands", "shoal.cli", "agents.process",
                   "simworld.world", "supervisor.process", "proto")
PURE = ["shoal.control", "shoal.geometry", "shoal.equilibria", "shoal.net", "supervisor.priority",
        "simworld.dynamics", "simworld.perception", "simworld.safety", "simworld.target",
        "simworld.deadline"]
NOT_PURE = {"shoal.equilibria.plot"}  # matplotlib figures of chapter 5


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = f
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    return isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def _imports(name: str, path: Path) -> set[str]:
    """Every module `name` imports (module level or inside functions), TYPE_CHECKING aside."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, ast.Import):
                found.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    here = name.split(".") if is_pkg else name.split(".")[:-1]
                    here = here[:len(here) - child.level + 1]
                    base = ".".join([*here, base] if base else here)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    found.add(sub if sub in MODULES else base)
            visit(child)

    visit(tree)
    return found


GRAPH = {m: {i for i in _imports(m, p) if i in MODULES and i != m} for m, p in MODULES.items()}


def _cycles(graph: dict[str, set[str]] = GRAPH) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_nothing_imports_in_a_cycle():
    assert len(GRAPH) > 100  # the walk found the tree
    assert _cycles() == []


LIBRARY = ("shoal.control", "shoal.geometry", "shoal.equilibria", "shoal.net", "shoal.results",
           "shoal.errors", "proto")


def _package(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "shoal" and len(parts) > 1 else parts[0]


def test_the_library_packages_form_layers():
    """Between the packages of math, geometry and results, imports go one way (geometry never
    imports control back, and so on)."""
    graph: dict[str, set[str]] = {p: set() for p in LIBRARY}
    for m, deps in GRAPH.items():
        if _package(m) in LIBRARY:
            graph[_package(m)] |= {_package(d) for d in deps if _package(d) in LIBRARY} - {
                _package(m)}
    assert _cycles(graph) == []
    assert "shoal.control" in graph["shoal.equilibria"]  # the walk sees package edges


def _pure_modules() -> list[str]:
    return sorted(m for m in MODULES if any(m == p or m.startswith(p + ".") for p in PURE)
                  and m not in NOT_PURE)


def _reach(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        for i in GRAPH[m]:
            if i not in seen:
                seen.add(i)
                todo.append(i)
    return seen


def test_pure_math_imports_no_bus_wire_format_or_process_module():
    bad = {}
    for m in _pure_modules():
        reach = _reach(m) | {m}
        libs = {i.split(".")[0] for r in reach for i in _imports(r, MODULES[r])}
        hits = sorted({lib for lib in FORBIDDEN_LIBS if lib in libs}
                      | {r for r in reach if r.startswith(PROCESS_MODULES)})
        if hits:
            bad[m] = hits
    assert bad == {}


def test_pure_math_really_loads_without_the_bus():
    """The same, asked of the interpreter: importing every pure module loads none of them."""
    mods = _pure_modules()
    code = (f"import sys\nfor m in {mods!r}: __import__(m)\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN_LIBS!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("package,command", [
    ("agents", "agent"), ("simworld", "world"), ("supervisor", "supervisor"),
    ("shoal.recorder", "recorder"), ("shoal.mavlink", "bridge mavlink"),
    ("shoal.foxglove", "bridge foxglove"), ("shoal.router", "router")])
def test_every_process_runs_with_python_m(package, command):
    out = subprocess.run([sys.executable, "-m", package, "--help"], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert f"usage: shoal {command}" in out.stdout
