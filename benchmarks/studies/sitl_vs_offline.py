"""Tracking on the real autopilots (ArduCopter SITL, PX4 SITL) against the
offline simulation of the same mission, velocity output.

    python benchmarks/sitl_vs_offline.py [--speedup 10] [--only ardupilot|px4]

Each flight is a cold boot of a fresh SITL (found as tests/sitl.py says) and
a whole mission: ready, mode, arm, take off, track, hold. PX4 flies each
mission lifted by 2.5 m (its height estimate wanders). Prints one row per
autopilot and mission: RMS, p95 and max error, tracking duration, setpoints,
wall time of the flight, and the RMS over the offline RMS.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.core.mission import load_mission  # noqa: E402
from apf_gcs.tools.offline import simulate  # noqa: E402
from apf_gcs.testing.procs import MISSION_DIR, MISSION_NAMES, fly_sitl, sitl_missing  # noqa: E402

# (autopilot, law flags): PX4 twice, with the paper's 1 m/s cap on |V_Cr| and with 1.5 m/s (see README)
RUNS = (("ardupilot", ("--paper",)), ("px4", ("--paper",)), ("px4", ("--paper", "--vcr-limit", "1.5")))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--only", choices=("ardupilot", "px4"), default=None)
    a = ap.parse_args()
    print("| autopilot | law | mission | offline RMS [m] | RMS [m] | p95 [m] | max [m] | tracked [s] | setpoints "
          "| wall [s] | RMS / offline |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for kind, law in RUNS:
        if a.only not in (None, kind):
            continue
        law_name = " ".join(law)
        if (missing := sitl_missing(kind)) is not None:
            print(f"| {kind} | | | {missing} | | | | | | | |")
            continue
        for mission in MISSION_NAMES:
            path = MISSION_DIR / f"{mission}.yaml"
            offline = simulate(load_mission(path), output="velocity").metrics.rms_error_m
            s, err, wall = fly_sitl(kind, path, a.speedup, law)
            if s is None:
                print(f"| {kind} | {law_name} | {mission} | {offline:.3f} | {err} | | | | | | |")
                continue
            print(f"| {kind} | {law_name} | {mission} | {offline:.3f} | {s['rms_error_m']:.3f} "
                  f"| {s['p95_error_m']:.3f} | {s['max_error_m']:.3f} | {s['duration_s']:.0f} | {s['setpoints']} "
                  f"| {wall:.1f} "
                  f"| {s['rms_error_m'] / offline:.2f} |", flush=True)


if __name__ == "__main__":
    main()
