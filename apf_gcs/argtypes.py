"""Command-line value types shared by apf-gcs and apf-sim: a number checked
for finiteness and range, and an argparse parser whose errors are one line.
Part of the tracking core (no controller, no simulator)."""

from __future__ import annotations

import argparse
import math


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
