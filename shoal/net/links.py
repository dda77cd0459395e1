"""Packet loss and latency emulation at the receiving end of a link, seeded and reproducible.

A `LinkModel` decides, message by message, whether a message is dropped and when it is
delivered. Each link has its own numpy Generator seeded from (run seed, link name) and every
call to `deliver` consumes exactly three uniform draws (loss, Gilbert-Elliott transition,
jitter), in send order, so the decisions depend only on the seed, the link name and the order
of the messages on that link: never on wall-clock timing or on the model chosen.

Loss models (`network.loss`):
- none: nothing lost.
- bernoulli: each message lost independently with probability p.
- gilbert_elliott: two-state Markov chain, stepped once per message: good -> bad with p_gb,
  bad -> good with p_bg; lost with loss_good in good, loss_bad in bad. Mean bad-state run
  1/p_bg messages; long-run loss p_gb/(p_gb+p_bg) loss_bad + p_bg/(p_gb+p_bg) loss_good.
  Alternatively give rate (long-run loss) and burst (mean burst length in messages), with
  loss_good = 0, loss_bad = 1: p_bg = 1/burst, p_gb = rate p_bg / (1 - rate).
- distance: loss grows with distance from a router at `router` [x, y]: per hop (transmitter to
  router, router to receiver) p(d) = p_min + (p_max - p_min) clip((d - d0) / (d1 - d0), 0, 1);
  a message is lost unless both hops get through. An unknown position counts as at the router.
Latency: delivered at t_send + latency + jitter U(0, 1), so the delay lies in
[latency, latency + jitter].
Overrides (`network.overrides`): list of {start, end, links = ["pattern", ...], loss = {...},
latency, jitter}; while start <= t_send < end, on links matching one of the fnmatch patterns
(default all), the given keys replace the base ones (e.g. a target-link outage:
{start = 300, end = 330, links = ["target*"], loss = {model = "bernoulli", p = 1.0}}).
"""

from __future__ import annotations

import fnmatch
import hashlib
from typing import Any

import numpy as np

# at import, not on the first link's first message: numpy loads numpy.random lazily, and that
# took 7-10 ms of an agent's main loop inside its first ticks (docs/performance.md
# "Real-time scheduling": every agent at once, so those ticks were late)
from numpy.random import PCG64, Generator, SeedSequence

from shoal.checks import number as _number
from shoal.defaults import setting
from shoal.errors import ScenarioError

LOSS_PARAMS: dict[str, dict[str, Any]] = {
    "none": {},
    "bernoulli": {"p": 0.0},
    "gilbert_elliott": {"p_gb": None, "p_bg": None, "loss_good": 0.0, "loss_bad": 1.0,
                        "rate": None, "burst": None},
    "distance": {"router": [0.0, 0.0], "d0": 50.0, "d1": 200.0, "p_min": 0.0, "p_max": 1.0},
}
PROBABILITIES = {"p", "p_gb", "p_bg", "loss_good", "loss_bad", "p_min", "p_max"}


def validate_loss(table: Any, key: str) -> dict[str, Any]:
    """Check a loss table and return it complete (Gilbert-Elliott in p_gb/p_bg form)."""
    if not isinstance(table, dict):
        raise ScenarioError(key, "expected a table like {model = \"bernoulli\", p = 0.1}")
    model = table.get("model", "none")
    if not isinstance(model, str) or model not in LOSS_PARAMS:
        raise ScenarioError(f"{key}.model", f"unknown loss model {model!r} "
                                            f"({', '.join(LOSS_PARAMS)})")
    allowed = LOSS_PARAMS[model]
    for k in table:
        if k != "model" and k not in allowed:
            raise ScenarioError(f"{key}.{k}", f"unknown key for loss model {model!r}")
    out: dict[str, Any] = {"model": model}
    for k, default in allowed.items():
        v = table.get(k, default)
        if v is None:
            out[k] = None
        elif k == "router":
            if not isinstance(v, list) or len(v) != 2:
                raise ScenarioError(f"{key}.router", "expected [x, y]")
            out[k] = [_number(f"{key}.router", x) for x in v]
        elif k in PROBABILITIES:
            out[k] = _number(f"{key}.{k}", v, 0.0, 1.0)
        else:
            out[k] = _number(f"{key}.{k}", v, 0.0)
    if model == "gilbert_elliott":
        _gilbert_elliott(out, table, key)
    if model == "distance" and not out["d1"] > out["d0"]:
        raise ScenarioError(f"{key}.d1", "must be greater than d0")
    return out


def _gilbert_elliott(out: dict[str, Any], table: dict[str, Any], key: str) -> None:
    by_rate = "rate" in table or "burst" in table
    by_prob = "p_gb" in table or "p_bg" in table
    if by_rate == by_prob:
        raise ScenarioError(key, "give either p_gb and p_bg, or rate and burst")
    if by_rate:
        if out["rate"] is None or out["burst"] is None:
            raise ScenarioError(key, "rate and burst go together")
        if not 0 <= out["rate"] < 1:
            raise ScenarioError(f"{key}.rate", "must be in [0, 1)")
        if not out["burst"] >= 1:
            raise ScenarioError(f"{key}.burst", "mean burst length in messages, >= 1")
        if "loss_good" in table or "loss_bad" in table:
            raise ScenarioError(key, "rate/burst imply loss_good = 0, loss_bad = 1")
        out["p_bg"] = 1.0 / out["burst"]
        out["p_gb"] = out["rate"] * out["p_bg"] / (1.0 - out["rate"])
        if out["p_gb"] > 1:
            raise ScenarioError(f"{key}.rate", "too high for this burst length (p_gb > 1)")
    elif out["p_gb"] is None or out["p_bg"] is None:
        raise ScenarioError(key, "p_gb and p_bg go together")
    if out["p_gb"] + out["p_bg"] == 0:
        raise ScenarioError(f"{key}.p_bg", "p_gb and p_bg cannot both be 0")


def links_from_scenario(scenario: dict[str, Any]) -> dict[str, Any]:
    """Validate network.loss / latency / jitter / overrides; return the LinkModel config."""
    cfg: dict[str, Any] = {
        "loss": validate_loss(setting(scenario, "network.loss"), "network.loss"),
        "latency": _number("network.latency", setting(scenario, "network.latency"), 0.0),
        "jitter": _number("network.jitter", setting(scenario, "network.jitter"), 0.0),
        "overrides": [],
    }
    overrides = setting(scenario, "network.overrides")
    if not isinstance(overrides, list):
        raise ScenarioError("network.overrides", "expected a list of tables")
    for i, ov in enumerate(overrides):
        k = f"network.overrides[{i}]"
        if not isinstance(ov, dict):
            raise ScenarioError(k, "expected a table")
        for name in ov:
            if name not in ("start", "end", "links", "loss", "latency", "jitter"):
                raise ScenarioError(f"{k}.{name}", "unknown key")
        start = _number(f"{k}.start", ov.get("start", 0.0), 0.0)
        end = _number(f"{k}.end", ov["end"]) if "end" in ov else float("inf")
        if not end > start:
            raise ScenarioError(f"{k}.end", "must be after start")
        links = ov.get("links", ["*"])
        if not isinstance(links, list) or not all(isinstance(s, str) for s in links):
            raise ScenarioError(f"{k}.links", "expected a list of link-name patterns")
        item: dict[str, Any] = {"start": start, "end": end, "links": list(links)}
        if "loss" in ov:
            item["loss"] = validate_loss(ov["loss"], f"{k}.loss")
        for name in ("latency", "jitter"):
            if name in ov:
                item[name] = _number(f"{k}.{name}", ov[name], 0.0)
        cfg["overrides"].append(item)
    return cfg


def link_seed(seed: int, link: str) -> SeedSequence:
    """Seed of one link's Generator: the run seed and a stable hash of the link name."""
    digest = hashlib.sha256(link.encode()).digest()
    return SeedSequence([int(seed) & 0xFFFFFFFF, int.from_bytes(digest[:8], "little")])


def hop_loss(d: float, loss: dict[str, Any]) -> float:
    """p(d) of the distance model for one hop."""
    ramp = np.clip((d - loss["d0"]) / (loss["d1"] - loss["d0"]), 0.0, 1.0)
    return float(loss["p_min"] + (loss["p_max"] - loss["p_min"]) * ramp)


class LinkModel:
    """Loss and latency of one directed link, e.g. 'vehicle1->vehicle2' or 'target->vehicle2'."""

    def __init__(self, config: dict[str, Any], seed: int, link: str) -> None:
        self.config, self.link = config, link
        self.rng = Generator(PCG64(link_seed(seed, link)))
        self.bad = False  # Gilbert-Elliott state
        self.sent = self.delivered = self.dropped = 0
        self.overrides = [o for o in config.get("overrides", [])
                          if any(fnmatch.fnmatchcase(link, pat) for pat in o["links"])]

    def _active(self, t: float) -> tuple[dict[str, Any], float, float]:
        loss, lat, jit = self.config["loss"], self.config["latency"], self.config["jitter"]
        for o in self.overrides:
            if o["start"] <= t < o["end"]:
                loss, lat, jit = o.get("loss", loss), o.get("latency", lat), o.get("jitter", jit)
        return loss, lat, jit

    def loss_probability(self, loss: dict[str, Any], rx_pos: np.ndarray | None,
                         tx_pos: np.ndarray | None) -> float:
        model = loss["model"]
        if model == "bernoulli":
            return loss["p"]
        if model == "gilbert_elliott":
            return loss["loss_bad"] if self.bad else loss["loss_good"]
        if model == "distance":
            router = np.asarray(loss["router"])
            through = 1.0
            for pos in (tx_pos, rx_pos):
                if pos is not None:
                    d = float(np.hypot(*(np.asarray(pos, float)[:2] - router)))
                    through *= 1.0 - hop_loss(d, loss)
            return 1.0 - through
        return 0.0

    def deliver(self, t_send: float, rx_pos: np.ndarray | None = None,
                tx_pos: np.ndarray | None = None) -> float | None:
        """Sim time at which to deliver a message sent at t_send, or None if it is dropped."""
        u_loss, u_ge, u_jit = self.rng.random(3)
        loss, lat, jit = self._active(t_send)
        if loss["model"] == "gilbert_elliott":  # step the chain, then draw the loss
            self.bad = u_ge >= loss["p_bg"] if self.bad else u_ge < loss["p_gb"]
        self.sent += 1
        if u_loss < self.loss_probability(loss, rx_pos, tx_pos):
            self.dropped += 1
            return None
        self.delivered += 1
        return float(t_send + lat + jit * u_jit)

    def counters(self) -> dict[str, int]:
        return {"sent": self.sent, "delivered": self.delivered, "dropped": self.dropped}
