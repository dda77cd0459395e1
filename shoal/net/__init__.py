"""Network emulation: per-link packet loss and latency (docs/mpf.md, 'network')."""

from shoal.net.links import LinkModel, links_from_scenario

__all__ = ["LinkModel", "links_from_scenario"]
