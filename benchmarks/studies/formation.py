"""Formations on the real autopilots, the whole missions: issue 21's SITL goals.

Three ArduCopter SITL followers on the figure eight (``missions/figure_eight_three.yaml``: abreast, 2 m
apart, the outer slots' paths cross at the turns) and two PX4 SIH followers (``figure_eight_two.yaml``),
each SITL at its own home and system id, one ``apf-gcs formation`` for all; ``--runs`` cold boots of each.
Per flight: each vehicle's slot RMS (the formation's world frame, from the target's start), the nearest
two vehicles in that frame and in the simulators' truth (SIM_STATE, HIL_STATE_QUATERNION), and the time
nearer than the minimum separation (the goal: 0).

    python benchmarks/studies/formation.py [--runs 3] [--kind ardupilot|px4|both] [--duration S]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.formation_flights import fly_formation
from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M, sitl_missing

CASES = {"ardupilot": ("figure_eight_three", [11, 12, 13], 5), "px4": ("figure_eight_two", [3, 4], 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--kind", choices=("ardupilot", "px4", "both"), default="both")
    ap.add_argument("--duration", type=float, default=None, help="of each mission (default its own: 200 s)")
    a = ap.parse_args()
    t0 = time.monotonic()
    print("| autopilot | mission | run | exit | slot RMS per vehicle [m] | slot max [m] | nearest two: estimate "
          "(truth) [m] | time nearer than 1 m [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in (("ardupilot", "px4") if a.kind == "both" else (a.kind,)):
        if (missing := sitl_missing(kind)) is not None:
            print(f"{kind}: skipped: {missing}")
            continue
        mission, instances, speedup = CASES[kind]
        extra = ["--alt-offset", str(SITL_ALT_OFFSET_M[kind])]
        if a.duration:
            extra += ["--duration", f"{a.duration:g}"]
        for run in range(a.runs):
            tmp = Path(tempfile.mkdtemp(prefix=f"formation-{kind}-"))
            f = fly_formation(kind, MISSION_DIR / f"{mission}.yaml", instances, speedup, tmp, *extra)
            s = f.summary
            rms = ", ".join("-" if r is None else f"{r:.3f}" for r in s.get("slot_rms_m", []))
            mx = ", ".join("-" if r is None else f"{r:.2f}" for r in s.get("slot_max_m", []))
            print(f"| {kind} (speed-up {speedup}) | {mission} | {run + 1} | {f.rc} | {rms} | {mx} | "
                  f"{s.get('min_separation_m', float('nan')):.2f} ({f.truth_min_separation_m:.2f}) | "
                  f"{s.get('inside_separation_s', float('nan')):g} |", flush=True)
            if f.rc != 0:  # its logs are kept
                print(f"  exit {f.rc}: {s.get('end_reason')}: {f.err.strip().splitlines()[-1:]}; logs in {tmp}")
            else:
                shutil.rmtree(tmp, ignore_errors=True)
    print(f"({time.monotonic() - t0:.0f} s)")


if __name__ == "__main__":
    main()
