"""The safety envelope on the flights that need it (docs/safety.md, "Measured").

    python benchmarks/studies/envelope.py [--only bundled|ardupilot]

* **bundled**: the issue's case, the paper's law in the AR Drone mapping against
  a 2 m/s wind it cannot beat, a 20 m fence (`apf-gcs --mission rectangle
  --output attitude --law paper --sim-param SIM_WIND_SPD=2 --fence-radius 20
  --speedup 20`), with the watchdog and without it (`--max-error 0`);
* **ardupilot**: ArduCopter SITL in a 10 m/s wind with its tilt held to
  1 degree (`--tilt-max 1`), a 15 m fence, the same two; the vehicle followed
  through the simulator's truth (SIM_STATE) during the flight and for a
  minute of its BRAKE after it.

Prints the exit, the end, how long after the error first passed --max-error
(5 m) the track ended, and how far from its take-off point the vehicle was.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR, gcs, sitl_missing
from apf_gcs.testing.sitl import Observer, Truth, start

MAX_ERROR_M = 5.0
WATCHDOG = (("watchdog", ()), ("fence alone", ("--max-error", "0")))


def after_bound_s(csv_path: Path) -> str:
    """Tracking seconds from the error's first passing MAX_ERROR_M to the track's last row."""
    with csv_path.open(newline="") as f:
        rows = [(float(r["t_s"]), float(r["error_m"])) for r in csv.DictReader(f)]
    passed = next((t for t, e in rows if e > MAX_ERROR_M), None)
    return "never passed" if passed is None else f"{rows[-1][0] - passed:.1f} s"


def bundled(name: str, flags: tuple[str, ...]) -> None:
    with tempfile.TemporaryDirectory() as logs:
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--mission", "rectangle", "--output", "attitude",
                            "--law", "paper", "--sim-param", "SIM_WIND_SPD=2", "--fence-radius", "20", "--speedup",
                            "20", *flags, "--log-dir", logs, "--quiet", "--json"], capture_output=True, text=True,
                           timeout=600)
        s = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"| apf-sim (bundled), 2 m/s wind | {name} | {r.returncode} | {s['end_reason']} "
              f"| {after_bound_s(Path(logs) / 'rectangle.csv')} | {s['farthest_from_home_m']:.1f} (estimate) |",
              flush=True)


def ardupilot(name: str, flags: tuple[str, ...]) -> None:
    params = {"SIM_WIND_SPD": 10, "SIM_WIND_DIR": 250, "SIM_WIND_TURB": 0}
    with start("ardupilot", 10, 8, observer=True, params=params) as sitl, tempfile.TemporaryDirectory() as logs:
        obs = Observer(sitl.observer_url)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            truth = Truth(obs, "ardupilot")
            flight = gcs("--connect", sitl.connect, *sitl.failsafe_flags,
                         "--mission", str(MISSION_DIR / "rectangle.yaml"), "--speedup",
                         "10", "--tilt-max", "1", "--fence-radius", "15", "--duration", "120", *flags,
                         log_dir=Path(logs))
            truth.follow(lambda: flight.poll() is not None, timeout_s=300)
            out, _ = flight.communicate(timeout=60)
            s = json.loads(out.strip().splitlines()[-1])
            at_end = truth.farthest_m
            truth.watch(60, 10)
            mode = obs.last["HEARTBEAT"].custom_mode
        finally:
            obs.close()
        print(f"| ArduCopter SITL, 10 m/s wind, --tilt-max 1 | {name} | {flight.returncode} | {s['end_reason']} "
              f"| {after_bound_s(Path(logs) / 'rectangle.csv')} | {at_end:.1f} at the end, {truth.farthest_m:.1f} "
              f"after a minute in mode {mode} (truth) |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", choices=("bundled", "ardupilot"), default=None)
    a = ap.parse_args()
    print("| flight | envelope | exit | end | ended after the error passed 5 m | farthest from take-off [m] |")
    print("|---|---|---:|---|---|---|")
    for name, flags in WATCHDOG:
        if a.only in (None, "bundled"):
            bundled(name, flags)
    for name, flags in WATCHDOG:
        if a.only in (None, "ardupilot"):
            if (missing := sitl_missing("ardupilot")) is not None:
                print(f"| ArduCopter SITL | {missing} | | | | |")
                break
            ardupilot(name, flags)


if __name__ == "__main__":
    main()
