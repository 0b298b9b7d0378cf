"""Attitude output with the multirotor stage against velocity output, on the
real autopilots (ArduCopter SITL, PX4 SITL), every mission, one run each, with
the paper's law and with the preview law (`--law preview`) in attitude output.

    python benchmarks/sitl_attitude.py [--speedup 10] [--only ardupilot|px4]

Each flight is a cold boot of a fresh SITL and a whole mission (PX4 2.5 m up).
Velocity output flies `--paper` (PX4 with --vcr-limit 1.5); attitude output
`--law paper --output attitude` (airframe multirotor, the default for a
vehicle that is not the bundled AR Drone), and the preview law with no
options (the defaults for a real vehicle). Errors are in each
autopilot's own position estimate, over the metrics window (from the
mission's start delay, 20 s, on).
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import MISSION_DIR, MISSION_NAMES, fly_sitl, sitl_missing  # noqa: E402

VELOCITY = {"ardupilot": ("--paper",), "px4": ("--paper", "--vcr-limit", "1.5")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--only", choices=("ardupilot", "px4"), default=None)
    a = ap.parse_args()
    print("| autopilot | mission | velocity RMS [m] | attitude RMS [m] | attitude / velocity | velocity max horiz. [m] "
          "| attitude max horiz. [m] | attitude p95 [m] | preview attitude RMS [m] | preview max horiz. [m] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for kind in ("ardupilot", "px4"):
        if a.only not in (None, kind):
            continue
        if (missing := sitl_missing(kind)) is not None:
            print(f"| {kind} | {missing} | | | | | | |")
            continue
        for mission in MISSION_NAMES:
            path = MISSION_DIR / f"{mission}.yaml"
            vel, verr, _ = fly_sitl(kind, path, a.speedup, VELOCITY[kind])
            att, aerr, _ = fly_sitl(kind, path, a.speedup, ("--law", "paper", "--output", "attitude"))
            pre, perr, _ = fly_sitl(kind, path, a.speedup, ())  # the defaults: preview, attitude
            if vel is None or att is None or pre is None:
                print(f"| {kind} | {mission} | {verr if vel is None else ''} | {aerr if att is None else ''} "
                      f"| | | | | {perr if pre is None else ''} | |", flush=True)
                continue
            print(f"| {kind} | {mission} | {vel['rms_error_m']:.3f} | {att['rms_error_m']:.3f} "
                  f"| {att['rms_error_m'] / vel['rms_error_m']:.2f} | {vel['max_horizontal_error_m']:.3f} "
                  f"| {att['max_horizontal_error_m']:.3f} | {att['p95_error_m']:.3f} | {pre['rms_error_m']:.3f} "
                  f"| {pre['max_horizontal_error_m']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
