"""Tracking error of live flights (apf-gcs + apf-sim on loopback) against the
offline simulation of the same mission and output mode.

    python benchmarks/live_vs_offline.py [--speedup 20]

Prints one row per mission and mode: the offline RMS, the live RMS, and their
ratio (the integration tests require it within 25 %).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.core.mission import load_mission  # noqa: E402
from apf_gcs.tools.offline import simulate  # noqa: E402

MISSION_NAMES = ("rectangle", "triangle", "circle", "figure_eight")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=float, default=20.0)
    a = ap.parse_args()
    print("| mission | output | offline RMS [m] | live RMS [m] | live / offline |")
    print("|---|---|---:|---:|---:|")
    for mission in MISSION_NAMES:
        path = MISSION_DIR / f"{mission}.yaml"
        for output in ("velocity", "attitude"):
            offline = simulate(load_mission(path), output=output).metrics.rms_error_m
            with tempfile.TemporaryDirectory() as logs:
                r = subprocess.run([sys.executable, "-m", "apf_gcs", "--mission", str(path), "--speedup",
                                    f"{a.speedup:g}", "--output", output, "--log-dir", logs, "--quiet", "--json"],
                                   capture_output=True, text=True, timeout=600)
            if r.returncode != 0:
                print(f"| {mission} | {output} | {offline:.3f} | failed: {r.stderr.strip()} | |")
                continue
            live = json.loads(r.stdout.strip().splitlines()[-1])["rms_error_m"]
            print(f"| {mission} | {output} | {offline:.3f} | {live:.3f} | {live / offline:.3f} |")


if __name__ == "__main__":
    main()
