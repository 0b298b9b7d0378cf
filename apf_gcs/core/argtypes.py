"""Value types shared by apf-gcs and apf-sim: a number checked for finiteness
and range, a strictly written number from a file or a datagram, and an
argparse parser whose errors are one line. Part of the tracking core (no
controller, no simulator)."""

from __future__ import annotations

import argparse
import math
import re


def require_non_negative(obj, names) -> None:
    """A parameter object's fields ``names``: each a finite number >= 0, else ValueError naming it."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def number(allow_inf: bool = False, minimum: float | None = 0.0):
    """An argparse type: a finite (or, if allowed, infinite) number >= minimum."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if math.isnan(value) or (math.isinf(value) and not (allow_inf and value > 0)):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum:g}, got {text!r}")
        return value

    return parse


def in_range(lo: float, hi: float, unit: str = "", minimum: float | None = 0.0):
    """An argparse type: a finite number in lo..hi (``unit`` named in the error)."""
    base = number(minimum=minimum)

    def parse(text: str) -> float:
        value = base(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in {lo:g}..{hi:g}{(' ' + unit) if unit else ''}, got {text!r}")
        return value

    return parse


def mavlink_id(text: str) -> int:
    """A MAVLink system or component id, 1..255."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be in 1..255, got {value}")
    return value


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line and exits 2."""

    def error(self, message: str):  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message}\n")


MAX_NUMBER_CHARS = 40
_PLAIN_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")  # no '_', 'nan', 'inf' or hex


def strict_float(text: str) -> float:
    """A decimal number as a sender or a CSV writes one, as a finite float; ValueError otherwise.

    Python's ``float()`` also takes '1_000', 'nan', 'inf' and 4,000 digits: none of them here.
    """
    text = text.strip()
    if len(text) > MAX_NUMBER_CHARS or not _PLAIN_NUMBER.fullmatch(text):
        raise ValueError(f"not a plain number: {text[:MAX_NUMBER_CHARS]!r}")
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"out of range: {text!r}")
    return x


ACCEPTED_FORMS = ("udpin:HOST:PORT", "udp:HOST:PORT (both listen)", "udpout:HOST:PORT", "tcp:HOST:PORT",
                  "tcpin:HOST:PORT", "/dev/ttyACM0[,BAUD]", "MAVSDK's udp://[HOST]:PORT, udpin://, udpout://, "
                  "tcp://HOST:PORT, serial:///dev/ttyACM0[:BAUD]")


def connection_string(text: str) -> str:
    """A vehicle connection as pymavlink spells it, from its own form or MAVSDK's; ValueError
    naming the string and the accepted forms otherwise."""
    def bad(why: str) -> ValueError:
        return ValueError(f"{text!r}: {why} (accepted: {'; '.join(ACCEPTED_FORMS)})")

    t = text.strip()
    if "://" in t:  # MAVSDK: udp:// and udpin:// listen, udpout:// and tcp:// connect
        scheme, _, rest = t.partition("://")
        if scheme == "serial":
            dev, _, baud = rest.rpartition(":") if rest.count(":") == 1 else (rest, "", "")
            if not dev.startswith("/"):
                raise bad("a serial device is an absolute path")
            if baud and not baud.isdigit():
                raise bad(f"the baud rate {baud!r} is not a number")
            return f"{dev},{baud}" if baud else dev
        kinds = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpin": "tcpin"}
        if scheme not in kinds:
            raise bad(f"unknown scheme {scheme}://")
        host, _, port = rest.rpartition(":")
        t = f"{kinds[scheme]}:{host or ('0.0.0.0' if kinds[scheme] in ('udpin', 'tcpin') else '127.0.0.1')}:{port}"
    if t.startswith("/") or t.upper().startswith("COM"):  # a serial device, optionally ",BAUD"
        dev, _, baud = t.partition(",")
        if baud and not baud.isdigit():
            raise bad(f"the baud rate {baud!r} is not a number")
        return t
    kind, sep, rest = t.partition(":")
    if not sep or kind not in ("udpin", "udpout", "udp", "tcp", "tcpin", "udpbcast"):
        raise bad("unknown form")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise bad("expected KIND:HOST:PORT")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise bad(f"the port {port!r} is not in 0..65535")
    return f"{kind}:{host}:{int(port)}"


def speedup_or_max(text: str) -> float:
    """An argparse type: a speed-up in 0.01..1000, or ``max`` (``math.inf``: as fast as the cores allow, for a
    simulator in lockstep)."""
    if text.strip().lower() == "max":
        return math.inf
    return in_range(0.01, 1000.0)(text)


def show_speedup(value: float) -> str:
    return "max" if math.isinf(value) else f"{value:g}"


def whole(lo: int, hi: int, text: str) -> int:
    """A whole number in lo..hi (argparse's error otherwise)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"must be in {lo}..{hi}, got {value}")
    return value
