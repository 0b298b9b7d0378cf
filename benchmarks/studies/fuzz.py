"""Hostile inputs on every path that takes them: 100,000 each by default.

    python benchmarks/fuzz.py [--n 100000] [--paths lps,gcs,sim,mission,params]

Prints one row per path: inputs, inputs counted (accepted, or refused and
counted), tracebacks, hangs (an input over 1 s), non-finite values out (a
setpoint, the vehicle's state, a target sample, a parsed value), the traced
memory's growth from a tenth of the way to the end, and the rate. The inputs
are made in apf_gcs/testing/fuzzing.py; tests/unit/test_fuzz.py runs the same paths shortly.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing import fuzzing  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--paths", default=",".join(fuzzing.PATHS))
    a = ap.parse_args()
    print("| path | inputs | counted | tracebacks | hangs | non-finite out | memory growth [kB] | inputs/s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    reports = []
    for name in a.paths.split(","):
        rep = fuzzing.PATHS[name](a.n)
        reports.append(rep)
        print(rep.row(), flush=True)
        for ex in rep.examples:
            print(f"    e.g. {ex}")
    t = fuzzing.totals(reports)
    print(f"total: {t['tracebacks']} tracebacks, {t['slow']} hangs, {t['non_finite_out']} non-finite out")
    return 0 if not any(t.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
