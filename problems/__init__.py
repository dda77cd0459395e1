"""The problem files shipped with Shoal: installed as the package data of `shoal.problems` (see
shoal/shipped.py); `shoal analyze NAME` reads NAME.toml. The format is in docs/equilibria.md."""
