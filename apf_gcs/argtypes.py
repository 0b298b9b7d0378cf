"""Value types shared by apf-gcs and apf-sim: a number checked for finiteness
and range, a strictly written number from a file or a datagram, and an
argparse parser whose errors are one line. Part of the tracking core (no
controller, no simulator)."""

from __future__ import annotations

import argparse
import math
import re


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
