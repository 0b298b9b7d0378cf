"""Landings on ArduCopter SITL's own ship, judged by ArduPilot's simulator.

For each ship speed and deck radius of issue 18's table (1 m/s with a 0.75 m
deck, 3 m/s with 0.5 m), ``--runs`` cold boots of ArduCopter SITL instance 0
with its ship (still until the vehicle is airborne, then set by PARAM_SET),
each one apf-gcs flight with the defaults: ``--target mavlink:17 --end
land-on-target --pad-radius DECK --duration 60``. Per landing:

* **rides the deck**: after the disarm, for 10 s of vehicle time, the vehicle's
  truth (SIM_STATE) keeps within the deck's radius of the ship's centre and
  moves at the ship's speed (ArduPilot carries only a vehicle landed on it);
* **touchdown error (truth)**: at the touchdown's vehicle time, the dataflash
  log's SIM (the simulator's own position, on the vehicle's clock) against the
  ship's beacon (its time_boot_ms, the same clock), both interpolated;
* **vertical speed at touchdown**: the summary's, the vehicle's own estimate
  as it last moved before the deck stopped it;
* **tracking**: the horizontal error of the vehicle's GLOBAL_POSITION_INT to the
  ship's beacon interpolated to the same time_boot_ms (one SITL clock), from
  20 s to 60 s of the track, from the flight's .tlog.

PX4 SIH has no deck: ``--px4`` adds ``--runs`` landings on the virtual pad of
``missions/pad.yaml`` (1 m/s), the touchdown error in PX4's estimate as the
descent stopped.

    python benchmarks/studies/ship_landing.py [--runs 10] [--speedup 10] [--abort] [--px4 [--px4-only]]
        [--px4-speedup 5]

``--abort`` adds the abort cases, ``--runs`` / 2 of each: a ship that speeds up
from 1 to 5 m/s once the vehicle is below 0.8 m, 0.3 m (the commit height) and
0.15 m, and a beacon that stops once it is below 1 m (SIM_SHIP_ENABLE 0:
ArduPilot's ship then neither reports nor carries).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.procs import sitl_missing
from apf_gcs.testing.ship import beacon_tracking, land_on_ship

CASES = ((1.0, 0.75), (3.0, 0.5))
TRACK_S = 60.0
SPEED_UP_BELOW_M = (0.8, 0.3, 0.15)  # in the descent, at the commit height, and a few centimetres above the deck


def track_start_s(csv_path: Path) -> float | None:
    """The vehicle time (s) at which the track began: the log's first row, less its mission time."""
    import csv

    with csv_path.open() as fh:
        row = next(csv.DictReader(fh), None)
    return None if row is None else float(row["vehicle_time_ms"]) / 1000.0 - float(row["t_s"])


def one(speed: float, deck: float, speedup: int, below=None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        rc, s, err, ride = land_on_ship(Path(tmp), speed, deck, speedup, duration_s=TRACK_S, below=below)
        rms = mx = float("nan")
        csv_path, tlog = Path(tmp) / "mavlink.csv", Path(tmp) / "flight.tlog"
        if csv_path.exists() and tlog.exists() and (t0 := track_start_s(csv_path)) is not None:
            rms, mx, _ = beacon_tracking(tlog, t0 + 20.0, t0 + TRACK_S)
    return {"rc": rc, "reason": s.get("end_reason", err[-200:]), "landing": s.get("landing") or {}, "ride": ride,
            "track_rms": rms, "track_max": mx}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--abort", action="store_true")
    ap.add_argument("--px4", action="store_true")
    ap.add_argument("--px4-speedup", type=int, default=5, help="PX4 SIH's (at 10 on 2 cores its loops starve)")
    ap.add_argument("--px4-only", action="store_true", help="no ship landings: only --px4's")
    a = ap.parse_args()
    t_start = time.monotonic()
    if a.px4_only:
        px4_pad(a.runs, a.px4_speedup)
        print(f"({time.monotonic() - t_start:.0f} s)")
        return
    if (missing := sitl_missing("ardupilot")) is not None:
        raise SystemExit(f"ship_landing: {missing}")
    print("| ship speed | deck radius | landings that ride the deck | touchdown error, truth: median (max) [m] "
          "| vertical speed at touchdown: median (fastest) [m/s] | attempts | tracking RMS (max) [m] |")
    print("|---|---|---|---|---|---|---|")
    for speed, deck in CASES:
        runs = [one(speed, deck, a.speedup) for _ in range(a.runs)]
        rode = [r for r in runs if r["ride"] is not None and r["ride"].on_deck(deck)]
        offs = [r["ride"].touchdown_truth_m for r in rode if r["ride"].touchdown_truth_m == r["ride"].touchdown_truth_m]
        vz = [r["landing"]["touchdown"]["vertical_speed_m_s"] for r in runs if r["landing"].get("touchdown")]
        tr = [r["track_rms"] for r in runs if r["track_rms"] == r["track_rms"]]
        trm = [r["track_max"] for r in runs if r["track_max"] == r["track_max"]]
        attempts = [r["landing"].get("attempts", 0) for r in runs]
        print(f"| {speed:g} m/s | {deck:g} m | {len(rode)} of {len(runs)} | "
              f"{statistics.median(offs) if offs else float('nan'):.3f} ({max(offs, default=float('nan')):.3f}) | "
              f"{statistics.median(vz) if vz else float('nan'):.2f} ({min(vz, default=float('nan')):.2f}) | "
              f"{max(attempts, default=0)} at most | "
              f"{statistics.median(tr) if tr else float('nan'):.3f} ({max(trm, default=float('nan')):.3f}) |",
              flush=True)
        for r in runs:
            if r not in rode:
                print(f"  not on the deck: exit {r['rc']}: {r['reason']}; {r['ride']}")
    if a.abort:
        cases = tuple((f"the ship speeds up from 1 to 5 m/s below {h:g} m", (h, {"SIM_SHIP_SPEED": 5.0}))
                      for h in SPEED_UP_BELOW_M) + (("the beacon stops below 1 m", (1.0, {"SIM_SHIP_ENABLE": 0.0})),)
        for what, params in cases:
            for k in range(max(1, a.runs // 2)):
                r = one(1.0, 0.75, a.speedup, below=params)
                ride = r["ride"]
                td = r["landing"].get("touchdown") or {}
                truth = f", {ride.touchdown_truth_m:.3f} m in truth" if ride is not None else ""
                print(f"{what}, {k + 1}: exit {r['rc']}: {r['reason']}; aborts "
                      f"{[x['why'] for x in r['landing'].get('aborts', [])]}; touchdown {td or 'none'}{truth}; "
                      f"{'rides the deck' if ride is not None and ride.on_deck(0.75) else 'no deck ride'}", flush=True)
    if a.px4:
        px4_pad(a.runs, a.px4_speedup)
    print(f"({time.monotonic() - t_start:.0f} s)")


def px4_pad(runs: int, speedup: int) -> None:
    from apf_gcs.testing.procs import MISSION_DIR, finish, gcs
    from apf_gcs.testing.sitl import flown

    results = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            rc, s, err = flown("px4", speedup, 2, lambda sitl, tmp=tmp: finish(gcs(
                "--connect", sitl.connect, *sitl.failsafe_flags,
                "--sysid", str(sitl.sysid), "--mission", str(MISSION_DIR / "pad.yaml"),
                "--end", "land-on-target", "--speedup", str(speedup), log_dir=Path(tmp)), timeout_s=300))
        results.append((rc, s.get("end_reason", err[-200:]), (s.get("landing") or {})))
    landed = [r for r in results if r[0] == 0 and r[2].get("result") == "landed"]
    errs = [r[2]["touchdown"]["error_m"] for r in landed]
    vz = [r[2]["touchdown"]["vertical_speed_m_s"] for r in landed]
    print(f"PX4 SIH, virtual pad at 1 m/s (missions/pad.yaml): {len(landed)} of {len(results)} landed and disarmed; "
          f"touchdown error (estimate) median {statistics.median(errs) if errs else float('nan'):.3f} m, max "
          f"{max(errs, default=float('nan')):.3f} m; vertical speed median "
          f"{statistics.median(vz) if vz else float('nan'):.2f} m/s, fastest {min(vz, default=float('nan')):.2f}; "
          f"attempts at most {max((r[2].get('attempts', 0) for r in results), default=0)}", flush=True)
    for r in results:
        if r not in landed:
            print(f"  PX4 not landed: exit {r[0]}: {r[1]}")


if __name__ == "__main__":
    main()
