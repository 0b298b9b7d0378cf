"""Formations that assemble from where they boot and turn sharp corners, on the real autopilots (issue 32).

Each case is a formation (abreast, a wedge or a column), the homes it boots from (in a line along the
first leg of the course, across it, or closer together than the slots: 1.5 m apart on ArduCopter, 2.2 m on
PX4 (``CLOSE_M``), the minimum 1.2) and
a path with sharp turns (a 10 x 6 m rectangle's 90 deg corners, or an 8 m triangle's 120 deg turns, at
0.8 m/s). The missions are
written from ``MISSION`` below into a temporary folder. Three ArduCopter SITLs (speed-up 5) or two PX4
SIHs (real time), each from a cold boot, one ``apf-gcs formation`` for all. Judged on the simulators'
truth (SIM_STATE, HIL_STATE_QUATERNION): the nearest two vehicles, airborne, against the minimum
separation; each vehicle's slot RMS from the target's start; the exit.

    python benchmarks/studies/formation_corners.py [--kind ardupilot|px4] [--runs 5]
        [--shape abreast,wedge,column] [--homes along,across,close] [--path rectangle,triangle] [--busy 2]

``--busy N``: N busy loops (a pure-Python spin each) on the cores throughout.
"""

from __future__ import annotations

import argparse
import multiprocessing
import shutil
import tempfile
import time
from pathlib import Path

import yaml

from apf_gcs.testing.formation_flights import fly_formation
from apf_gcs.testing.procs import SITL_ALT_OFFSET_M, sitl_missing

MIN_SEPARATION_M = 1.2
SHAPES = {  # slots in the heading frame (x along the course, y to its left), m
    "ardupilot": {"abreast": [[0, 2], [0, 0], [0, -2]], "wedge": [[-1.5, 1.5], [0, 0], [-1.5, -1.5]],
                  "column": [[2, 0], [0, 0], [-2, 0]]},
    "px4": {"abreast": [[0, 1.5], [0, -1.5]], "wedge": [[0, 0], [-2, -2]], "column": [[1.25, 0], [-1.25, 0]]},
}
HOMES = {  # (east, north) m from vehicle 1's home; the course's first leg runs east
    "along": [(0, 0), (4, 0), (8, 0)], "across": [(0, 0), (0, 4), (0, 8)], "close": [(0, 0), (1.5, 0), (3.0, 0)],
}
# PX4 SIH's estimate wanders 0.3-0.4 m from its truth in the boot and the climb, before apf-gcs flies (its GPS
# placed a home 0.5 m off): its close homes are the minimum plus that wander for both, 2.2 m, still closer than
# every PX4 slot pair (abreast 3 m, column 2.5 m, wedge 2.8 m)
CLOSE_M = {"ardupilot": 1.5, "px4": 2.2}
PATHS = {
    "rectangle": [[12, 1.5], [12, 7.5], [2, 7.5], [2, 1.5]],  # 10 x 6 m, 90 deg corners: 32 m, 40 s a lap
    "triangle": [[10, 1.5], [6, 8.428203], [2, 1.5]],  # 8 m sides, 120 deg turns: 24 m, 30 s a lap
}
MISSION = {"start_m": [2, 1.5, 1.5], "drone_start_m": [0, 0, 0], "start_delay_s": 20, "speed_m_s": 0.8}
INSTANCES = {"ardupilot": [11, 12, 13], "px4": [3, 4]}
SPEEDUP = {"ardupilot": 5, "px4": 1}


def mission(folder: Path, kind: str, shape: str, path: str, start: tuple[float, float] | None = None) -> Path:
    """The case's mission file: the path once round and then some (every corner turned at least once);
    ``start``: the target's start (east, north m from vehicle 1's home), the path moved with it."""
    lap_s = {"rectangle": 40.0, "triangle": 30.0}[path]
    x0, y0 = MISSION["start_m"][:2]
    dx, dy = (start[0] - x0, start[1] - y0) if start is not None else (0.0, 0.0)
    points = [[x + dx, y + dy] for x, y in PATHS[path]]
    doc = {"name": f"{path}_{shape}", "description": f"{shape} formation about a {path}", **MISSION,
           "start_m": [x0 + dx, y0 + dy, MISSION["start_m"][2]],
           "duration_s": MISSION["start_delay_s"] + lap_s + 5, "path": [{"polyline": {"points_m": points}}],
           "formation": {"frame": "heading", "min_separation_m": MIN_SEPARATION_M, "slots_m": SHAPES[kind][shape]}}
    out = folder / f"{path}_{shape}.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def homes_m(kind: str, homes: str) -> list[tuple[float, float]]:
    """The case's homes for this autopilot ("close": CLOSE_M apart along the first leg)."""
    if homes == "close":
        return [(k * CLOSE_M[kind], 0.0) for k in range(3)]
    return HOMES[homes]


def spin() -> None:
    while True:
        pass


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--kind", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--shape", default="abreast,wedge,column")
    ap.add_argument("--homes", default="along,across,close")
    ap.add_argument("--path", default="rectangle,triangle")
    ap.add_argument("--busy", type=int, default=0, help="busy loops beside the flights")
    ap.add_argument("--start", default=None, help="the target's start, EAST,NORTH m from vehicle 1's home "
                    f"(default {MISSION['start_m'][0]:g},{MISSION['start_m'][1]:g})")
    a = ap.parse_args()
    if (missing := sitl_missing(a.kind)) is not None:
        raise SystemExit(f"{a.kind}: {missing}")
    busy = [multiprocessing.Process(target=spin, daemon=True) for _ in range(a.busy)]
    for b in busy:
        b.start()
    t0, n = time.monotonic(), len(INSTANCES[a.kind])
    folder = Path(tempfile.mkdtemp(prefix="formation-corners-"))
    print(f"{a.kind}, speed-up {SPEEDUP[a.kind]}, {a.busy} busy loops, min separation {MIN_SEPARATION_M} m\n")
    print("| shape | homes | path | run | exit | slot RMS per vehicle [m] | nearest two: estimate (truth) [m] "
          "| time nearer [s] |")
    print("|---|---|---|---|---|---|---|---|")
    bad = 0
    try:
        for shape in a.shape.split(","):
            for homes in a.homes.split(","):
                for path in a.path.split(","):
                    start = tuple(float(x) for x in a.start.split(",")) if a.start else None
                    m = mission(folder, a.kind, shape, path, start)  # type: ignore[arg-type]
                    for run in range(a.runs):
                        tmp = Path(tempfile.mkdtemp(prefix=f"corners-{a.kind}-"))
                        f = fly_formation(a.kind, m, INSTANCES[a.kind], SPEEDUP[a.kind], tmp,
                                          "--alt-offset", str(SITL_ALT_OFFSET_M[a.kind]),
                                          home_offsets_enu_m=homes_m(a.kind, homes)[:n])
                        s = f.summary
                        rms = ", ".join("-" if r is None else f"{r:.3f}" for r in s.get("slot_rms_m", []))
                        ok = (f.rc == 0 and f.truth_min_separation_m >= MIN_SEPARATION_M
                              and all(r is not None and r <= 0.25 for r in s.get("slot_rms_m", [None])))
                        bad += not ok
                        print(f"| {shape} | {homes} | {path} | {run + 1} | {f.rc} | {rms} | "
                              f"{s.get('min_separation_m', float('nan')):.2f} ({f.truth_min_separation_m:.2f}) | "
                              f"{s.get('inside_separation_s', float('nan')):g} |{'' if ok else ' **missed**'}",
                              flush=True)
                        if f.rc != 0:
                            print(f"  exit {f.rc}: {s.get('end_reason')}; logs in {tmp}")
                        else:
                            shutil.rmtree(tmp, ignore_errors=True)
    finally:
        for b in busy:
            b.terminate()
        shutil.rmtree(folder, ignore_errors=True)
    print(f"\n{bad} missed the goal (truth >= {MIN_SEPARATION_M} m, slot RMS <= 0.25 m, exit 0); "
          f"{time.monotonic() - t0:.0f} s")


if __name__ == "__main__":
    main()
