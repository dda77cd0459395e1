"""The scenarios shipped with Shoal: installed as the package data of `shoal.scenarios` (see
shoal/shipped.py); `shoal run NAME` runs NAME.toml. Every key is in docs/scenarios.md."""
