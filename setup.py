"""The package list, the one thing pyproject.toml cannot say: every package under shoal/,
agents/, supervisor/, simworld/ and proto/, plus the scenarios/ and problems/ folders as the
packages shoal.scenarios and shoal.problems (their mapping and package data are in
pyproject.toml; shoal/shipped.py reads them)."""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["shoal*", "agents*", "supervisor*", "simworld*",
                                        "proto*"]),
                "shoal.scenarios", "shoal.problems"])
