"""Files shipped with Shoal as package data, found by name.

The scenarios (the repository's scenarios/ folder, installed as the package `shoal.scenarios`)
and the problem files of `shoal analyze` and `shoal simulate` (problems/, `shoal.problems`) are
read through importlib.resources, so `shoal run cpf_star` works from a source tree, an editable
install and a wheel alike. A path that exists is always used as given; a bare name such as
`cpf_star` or `cpf_star.toml` (no folder in it) that is not a file finds the shipped one.
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from shoal.errors import ShoalError

SCENARIOS = "shoal.scenarios"
PROBLEMS = "shoal.problems"


def _files(package: str) -> Traversable:
    try:
        return resources.files(package)
    except ModuleNotFoundError:  # an editable install made before the folders were packages
        raise ShoalError(f"the package {package} is not installed: install Shoal again "
                         "(in a source tree: pip install -e .)") from None


def names(package: str) -> list[str]:
    """The shipped names (file stems) in `package`, sorted."""
    return sorted(f.name.removesuffix(".toml") for f in _files(package).iterdir()
                  if f.name.endswith(".toml"))


def shipped(package: str, name: str) -> Path | None:
    """The shipped file `name` (with or without .toml) of `package`, or None."""
    f = _files(package) / f"{name.removesuffix('.toml')}.toml"
    # installed as files (a wheel, an editable install or the source tree), never zipped
    return Path(str(f)) if f.is_file() else None


def find(arg: str | Path, package: str) -> Path:
    """`arg` when it exists or names a folder; else the shipped file of that name if there is
    one; else `arg` unchanged (the caller's read fails; `not_found_hint` says what to add)."""
    path = Path(arg)
    if path.exists() or path.parent != Path("."):
        return path
    return shipped(package, path.name) or path


def not_found_hint(arg: str | Path, package: str, what: str) -> str:
    """What to add to a not-found error for `arg`: nothing for a path with a folder; for a bare
    name, that no shipped `what` has it and which ones are shipped."""
    if Path(arg).parent != Path("."):
        return ""
    return f" (nor a shipped {what} of that name; shipped: {', '.join(names(package))})"
