"""How far each autopilot's reported velocity drifts from the rate of its own
position estimate, and what the velocity blend (`--velocity-blend`,
airframe.VelocityBlend) does about it in attitude output.

    python benchmarks/velocity_drift.py [--mission circle] [--speedup 10] [--only ardupilot|px4]

Each autopilot flies the mission twice from a cold boot, attitude output with
the preview law: with `--velocity-blend 0` (the velocity as reported) and with
the default. The drift is measured on the first flight's log: over windows of
T = 5 s, the position estimate's change against the integral of the reported
velocity, (p(t + T) - p(t) - integral of v) / T, its RMS over the flight and
the two horizontal axes. Errors are in each autopilot's own estimate, over the
metrics window (from the mission's start delay).
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import fly_sitl, sitl_missing  # noqa: E402

WINDOW_S = 5.0


def drift_rms_m_s(csv_path: Path) -> float:
    """The RMS over T-second windows of the position's mean rate minus the reported velocity's mean."""
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["vehicle_time_ms"]) for r in rows]) / 1000.0
    diffs = []
    for axis in ("e", "n"):
        p = np.array([float(r[f"drone_{axis}_m"]) for r in rows])
        v = np.array([float(r[f"drone_v{axis}_m_s"]) for r in rows])
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
        k = max(1, int(round(WINDOW_S / np.median(np.diff(t)))))
        diffs.append(((p[k:] - p[:-k]) - (integral[k:] - integral[:-k])) / (t[k:] - t[:-k]))
    return float(np.sqrt(np.mean(np.concatenate(diffs) ** 2)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", default="circle")
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--only", choices=("ardupilot", "px4"), default=None)
    a = ap.parse_args()
    path = MISSION_DIR / f"{a.mission}.yaml"
    print(f"| autopilot | drift over {WINDOW_S:g} s [m/s] | blend 0: RMS [m] | blend 0: max horiz. [m] "
          "| blend 0.3 s: RMS [m] | blend 0.3 s: max horiz. [m] |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind in ("ardupilot", "px4"):
        if a.only not in (None, kind):
            continue
        if (missing := sitl_missing(kind)) is not None:
            print(f"| {kind} | {missing} | | | | |")
            continue
        flags = ("--output", "attitude", "--law", "preview")
        with tempfile.TemporaryDirectory() as logs:
            raw, raw_err, _ = fly_sitl(kind, path, a.speedup, (*flags, "--velocity-blend", "0"), log_dir=Path(logs))
            drift = drift_rms_m_s(Path(logs) / f"{a.mission}.csv") if raw is not None else float("nan")
        blended, blend_err, _ = fly_sitl(kind, path, a.speedup, flags)
        if raw is None or blended is None:
            print(f"| {kind} | {raw_err if raw is None else ''} {blend_err if blended is None else ''} | | | | |")
            continue
        print(f"| {kind} | {drift:.3f} | {raw['rms_error_m']:.3f} | {raw['max_horizontal_error_m']:.3f} "
              f"| {blended['rms_error_m']:.3f} | {blended['max_horizontal_error_m']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
