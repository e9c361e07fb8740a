"""The scenario's radio fields: channel.timestamp, channel.mac, [channel.radio], [channel.asymmetry].

* ``timestamp = "app" | "mac"`` (default "app"): where protocols' timestamps are taken (``netsim.radio``).
* ``mac = "none" | "csma"`` (default "none"): independent links, or the shared medium (``netsim.medium``).
* ``[channel.radio]``: bit_rate_bps (250e3), frame_bytes (40, or {kind = bytes, default = bytes}),
  send, reception, receive (delay tables as ``channel.delay``: {kind = "uniform", low_s, high_s}, …),
  stamp_jitter_s (1e-6), and the CSMA parameters unit_backoff_s (320e-6), cca_s (128e-6),
  turnaround_s (192e-6), min_be (3), max_be (5), max_backoffs (4), capture_db (none) and
  path_loss_exponent (3.0).
* ``[channel.asymmetry]``: extra_s (a number, or {uniform = [lo, hi]} drawn per directed link) and
  links ([[u, v, extra_s], …], given directed links, overriding the law).

Under ``mac = "none"`` the access part is ``channel.delay`` (the link's draw, as today); under
``mac = "csma"`` the MAC makes it, so ``channel.delay`` must stay at its default. With none of
these set (or only at their defaults, tables absent) the channel takes exactly today's path.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from netsim.lab.fields import DELAYS, build_model, check_keys, check_table, construct, thaw
from netsim.radio import CHANNEL_KEYS, Asymmetry, Csma, Radio
from netsim.validate import MAX_TIME_S, ConfigError, check_int, check_nonnegative, show

__all__ = ["KEYS", "radio"]

KEYS = CHANNEL_KEYS  # channel keys beyond delay and loss
_CSMA = (
    "unit_backoff_s",
    "cca_s",
    "turnaround_s",
    "min_be",
    "max_be",
    "max_backoffs",
    "capture_db",
    "path_loss_exponent",
)
_PARTS = ("send", "reception", "receive")
_RADIO = ("bit_rate_bps", "frame_bytes", *_PARTS, "stamp_jitter_s", *_CSMA)
_DEFAULT_DELAY = {"kind": "constant", "delay_s": 1e-3}
_MOBILE = ("rwp", "random_walk", "gauss_markov", "sphere_walk", "trace")


def radio(channel: Mapping[str, Any], n: int, topology: Mapping[str, Any] | None = None) -> Radio | None:
    """The ``Radio`` a scenario's channel table describes; None for today's path (nothing radio set)."""
    timestamp = channel.get("timestamp", "app")
    if timestamp not in ("app", "mac"):
        raise ConfigError(f"channel.timestamp must be 'app' or 'mac', got {show(timestamp)}")
    mac = channel.get("mac", "none")
    if mac not in ("none", "csma"):
        raise ConfigError(f"channel.mac must be 'none' or 'csma', got {show(mac)}")
    tables = {key: channel[key] for key in ("radio", "asymmetry") if key in channel}
    if timestamp == "app" and mac == "none" and not tables:
        return None
    if mac == "csma" and "delay" in channel and thaw(channel["delay"]) != _DEFAULT_DELAY:
        raise ConfigError(
            "channel.delay: with channel.mac = 'csma' the MAC makes the access delay; "
            "leave channel.delay at its default (the parts are in [channel.radio])"
        )
    body = dict(check_table("channel.radio", tables.get("radio", {})))
    check_keys("channel.radio", body, set(_RADIO))
    params: dict[str, Any] = {"timestamp": timestamp}
    for key in _PARTS:
        if key in body:
            params[key] = build_model(f"channel.radio.{key}", body[key], DELAYS)
    if "frame_bytes" in body:
        params["frame_bytes"] = _frame_bytes(body["frame_bytes"])
    for key in ("bit_rate_bps", "stamp_jitter_s"):
        if key in body:
            params[key] = body[key]
    csma = {key: body[key] for key in _CSMA if key in body}
    if mac == "csma":
        if csma.get("capture_db") is not None and topology is not None and not _has_positions(topology):
            raise ConfigError(
                "channel.radio.capture_db needs node positions "
                "(topology.positions_m or a mobile topology kind)"
            )
        params["csma"] = construct("channel.radio", Csma, csma, "")
    elif csma:
        raise ConfigError(
            f"channel.radio.{sorted(csma)[0]} is a CSMA parameter: it needs channel.mac = 'csma'"
        )
    if "asymmetry" in tables:
        params["asymmetry"] = _asymmetry(tables["asymmetry"], n)
    return construct("channel.radio", Radio, params, "")


def _frame_bytes(value: Any) -> int | dict[str, int]:
    if isinstance(value, Mapping):
        out = {}
        for kind, size in value.items():
            out[str(kind)] = check_int(f"channel.radio.frame_bytes.{kind}", size, minimum=6)
        return out
    return check_int("channel.radio.frame_bytes", value, minimum=6)


def _asymmetry(value: Any, n: int) -> Asymmetry:
    body = check_table("channel.asymmetry", value)
    check_keys("channel.asymmetry", body, {"extra_s", "links"})
    law: Any = None
    extra = body.get("extra_s")
    if isinstance(extra, Mapping):
        check_keys("channel.asymmetry.extra_s", extra, {"uniform"})
        pair = extra.get("uniform")
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise ConfigError(f"channel.asymmetry.extra_s.uniform must be a pair [lo, hi], got {show(pair)}")
        lo = check_nonnegative("channel.asymmetry.extra_s.uniform[0]", pair[0], maximum=MAX_TIME_S, unit=" s")
        hi = check_nonnegative("channel.asymmetry.extra_s.uniform[1]", pair[1], maximum=MAX_TIME_S, unit=" s")
        if hi < lo:
            raise ConfigError(f"channel.asymmetry.extra_s.uniform must have hi >= lo, got [{lo:g}, {hi:g}]")
        law = ("uniform", lo, hi)
    elif extra is not None:
        law = check_nonnegative("channel.asymmetry.extra_s", extra, maximum=MAX_TIME_S, unit=" s")
    links: dict[tuple[int, int], float] = {}
    given = body.get("links", [])
    if not isinstance(given, list | tuple):
        raise ConfigError(f"channel.asymmetry.links must be a list of [u, v, extra_s], got {show(given)}")
    for i, entry in enumerate(given):
        field = f"channel.asymmetry.links[{i}]"
        if not isinstance(entry, list | tuple) or len(entry) != 3:
            raise ConfigError(f"{field} must be [u, v, extra_s], got {show(entry)}")
        u, v = (check_int(f"{field}[{j}]", entry[j], minimum=0) for j in (0, 1))
        if u >= n or v >= n or u == v:
            raise ConfigError(f"{field} must name two different nodes of 0..{n - 1}, got [{u}, {v}]")
        links[u, v] = check_nonnegative(f"{field}[2]", entry[2], maximum=MAX_TIME_S, unit=" s")
    return Asymmetry(law, links)


def _has_positions(topology: Mapping[str, Any]) -> bool:
    kind = topology.get("kind")
    return kind in _MOBILE or (kind == "static" and topology.get("positions_m") is not None)
