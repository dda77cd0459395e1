"""Shoal: robust and safety-critical multi-robot navigation as a distributed program over Zenoh."""

__version__ = "0.1.0"
