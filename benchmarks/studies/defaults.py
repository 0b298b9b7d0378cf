"""The defaults on a real autopilot against the paper's configuration, measured
in pairs: what apf-gcs flies with no law or output options (the preview law in
attitude output, through the multirotor stage) against `--paper` (the paper's
law in velocity output, its |V_Cr(x,y)| capped at 1 m/s), on

* ArduCopter SITL's own ship (`SIM_SHIP_*`), a 40 m circle at 1 and 3 m/s,
  followed by its beacon (`--target mavlink:17`, 5 Hz GLOBAL_POSITION_INT);
* a virtual target on the same kind of circle at 3 m/s (`fast-circle`, a
  mission written here), on ArduCopter and PX4;
* the paper's four missions, on ArduCopter and PX4 (PX4 2.5 m up).

    python benchmarks/studies/defaults.py [--speedup 10] [--only ship|fast|missions] [--autopilot ardupilot|px4]

Each flight is a cold boot of a fresh SITL. The horizontal RMS is over the
flight's log from --metrics-from on (20 s for the targets that move from the
start; the missions' own start delay, 20 s), in the autopilot's estimate;
`sqrt(RMS^2 - RMS_vertical^2)` of the summary. A flight that the envelope
ended (the watchdog: a target faster than the law lets the vehicle fly) is
shown with its exit code and reason, its error over what it flew.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR, MISSION_NAMES, SITL_ALT_OFFSET_M, fly_sitl, sitl_missing
from apf_gcs.testing.sitl import start

PAIRS = (("defaults", ()), ("--paper", ("--paper",)))
FAST_CIRCLE = """name: fast-circle
description: a 40 m circle at 3 m/s, as ArduCopter SITL's ship sails, from a standing start
start_m: [0.0, 0.0, 1.5]
start_delay_s: 5
speed_m_s: 3.0
duration_s: 131
path:
  - circle: {center_m: [0.0, 20.0], turns: 3}
"""


def horizontal_rms(s: dict) -> float:
    return math.sqrt(max(0.0, s["rms_error_m"] ** 2 - s["rms_vertical_error_m"] ** 2))


def row(what: str, kind: str, config: str, s: dict | None, err: str) -> None:
    if s is None:
        print(f"| {what} | {kind} | {config} | {err} | | | |", flush=True)
        return
    end = (s["end_reason"] if s["exit_code"] == 0
           else f"exit {s['exit_code']}: {s['end_reason']} at {s['duration_s']:.0f} s")
    print(f"| {what} | {kind} | {config} | {horizontal_rms(s):.3f} | {s['max_horizontal_error_m']:.3f} "
          f"| {s['law']} / {s['output']} | {end} |", flush=True)


def fly_ship(speed_m_s: float, speedup: int, flags: tuple[str, ...]) -> tuple[dict | None, str]:
    """The ship of ArduCopter SITL instance 0 (its beacon reaches only that one), followed for 120 s. The
    vehicle rides the deck while it boots, so it takes off wherever the ship has carried it: the fence
    (centred there) is 100 m, not the default 50 m, which the far side of the circle reaches."""
    params = {"SIM_SHIP_ENABLE": 1, "SIM_SHIP_SPEED": speed_m_s, "SIM_SHIP_PSIZE": 40}
    with start("ardupilot", speedup, instance=0, params=params) as sitl, tempfile.TemporaryDirectory() as logs:
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", sitl.connect, *sitl.failsafe_flags,
                            "--target", "mavlink:17",
                            "--speedup", str(speedup), "--duration", "120", "--metrics-from", "20",
                            "--fence-radius", "100", *flags,
                            "--log-dir", logs, "--quiet", "--json"], capture_output=True, text=True, timeout=600)
    if not r.stdout.strip():
        return None, f"exit {r.returncode}: {r.stderr.strip()[-120:]}"
    return json.loads(r.stdout.strip().splitlines()[-1]), ""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--only", choices=("ship", "fast", "missions"), default=None)
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None)
    a = ap.parse_args()
    kinds = [k for k in ("ardupilot", "px4") if a.autopilot in (None, k)]
    print("| target | autopilot | configuration | horizontal RMS [m] | max horizontal [m] | law / output | end |")
    print("|---|---|---|---:|---:|---|---|")
    t0 = time.monotonic()
    if a.only in (None, "ship") and "ardupilot" in kinds:
        if (missing := sitl_missing("ardupilot")) is not None:
            print(f"| ship | ardupilot | | {missing} | | | |")
        else:
            for speed in (1.0, 3.0):
                for name, flags in PAIRS:
                    s, err = fly_ship(speed, a.speedup, flags)
                    row(f"ship, {speed:g} m/s", "ardupilot", name, s, err)
    with tempfile.TemporaryDirectory() as tmp:
        fast = Path(tmp) / "fast-circle.yaml"
        fast.write_text(FAST_CIRCLE)
        runs = ([("fast circle, 3 m/s", fast)] if a.only in (None, "fast") else []) + (
            [(m, MISSION_DIR / f"{m}.yaml") for m in MISSION_NAMES] if a.only in (None, "missions") else [])
        for what, path in runs:
            for kind in kinds:
                if (missing := sitl_missing(kind)) is not None:
                    print(f"| {what} | {kind} | | {missing} | | | |")
                    continue
                for name, flags in PAIRS:
                    window = ("--metrics-from", "20") if path == fast else ()
                    s, err, _ = fly_sitl(kind, path, a.speedup, (*flags, *window, "--fence-radius", "60"),
                                         any_exit=True)
                    row(what + (f", {SITL_ALT_OFFSET_M[kind]:g} m up" if SITL_ALT_OFFSET_M[kind] else ""), kind,
                        name, s, err)
    print(f"\n{time.monotonic() - t0:.0f} s of wall time")


if __name__ == "__main__":
    main()
