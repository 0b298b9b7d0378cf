"""Formations on the real autopilots, the whole missions: issue 21's SITL goals.

Three ArduCopter SITL followers on the figure eight (``missions/figure_eight_three.yaml``: abreast, 2 m
apart, the outer slots' paths cross at the turns) and two PX4 SIH followers (``figure_eight_two.yaml``),
each SITL at its own home and system id, one ``apf-gcs formation`` for all; ``--runs`` cold boots of each.
Per flight: each vehicle's slot RMS (the formation's world frame, from the target's start), the nearest
two vehicles in that frame and in the simulators' truth (SIM_STATE, HIL_STATE_QUATERNION), and the time
nearer than the minimum separation (the goal: 0).

    python benchmarks/studies/formation.py [--runs 3] [--kind ardupilot|px4|both] [--duration S]
    python benchmarks/studies/formation.py --pole [--runs 3] [--kind ardupilot|px4|both]

``--pole``: the three ArduCopters on the circle with a pole on its path (``missions/circle_pole_three.yaml``:
the middle slot drives through it), the two PX4 SIHs on ``circle_pole_two.yaml`` (the first slot drives
through it), each flight paired with one of the same mission without the pole. Per
vehicle: the nearest it came to the pole's margin in the world frame (its CSV's position plus its origin:
the estimate; and the simulator's truth), how far its estimate was off the truth, and its slot RMS while its slot was
``AWAY_M`` clear of the margin, with the pole and without it (issue 21: within 10 %).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import yaml

from apf_gcs.core.mission import load_mission
from apf_gcs.core.obstacles import ObstacleField
from apf_gcs.core.shapes import translated
from apf_gcs.testing.formation_flights import fly_formation
from apf_gcs.testing.obstacle_flights import AWAY_M, rms_away
from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M, sitl_missing

CASES = {"ardupilot": ("figure_eight_three", [11, 12, 13], 5), "px4": ("figure_eight_two", [3, 4], 1)}
POLE_CASES = {"ardupilot": ("circle_pole_three", [11, 12, 13], 5), "px4": ("circle_pole_two", [3, 4], 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--kind", choices=("ardupilot", "px4", "both"), default="both")
    ap.add_argument("--duration", type=float, default=None, help="of each mission (default its own: 200 s)")
    ap.add_argument("--pole", action="store_true", help="the circle with a pole, with and without it")
    a = ap.parse_args()
    t0 = time.monotonic()
    kinds = ("ardupilot", "px4") if a.kind == "both" else (a.kind,)
    if a.pole:
        for kind in kinds:
            pole(kind, a.runs)
        print(f"({time.monotonic() - t0:.0f} s)")
        return
    print("| autopilot | mission | run | exit | slot RMS per vehicle [m] | slot max [m] | nearest two: estimate "
          "(truth) [m] | time nearer than 1 m [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in kinds:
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


def per_vehicle(log_dir: Path, summary: dict, mission: str, field: ObstacleField, from_s: float):
    """Each vehicle's (nearest to a margin in the world frame, its slot RMS away from the obstacles)."""
    import csv

    out = []
    for k, o in enumerate(summary.get("origins_enu_m") or [], start=1):
        csv_path = log_dir / f"vehicle-{k}" / f"{mission}.csv"
        if o is None or not csv_path.exists():
            out.append((float("nan"), float("nan")))
            continue
        local = ObstacleField(tuple(translated(ob, (-o[0], -o[1], 0.0)) for ob in field.obstacles))
        rows = list(csv.DictReader(csv_path.open()))
        nearest = min((local.clearance_m((float(r["drone_e_m"]), float(r["drone_n_m"]), float(r["drone_u_m"])))
                       for r in rows), default=float("nan"))
        out.append((nearest, rms_away(csv_path, local, from_s)))
    return out


def pole(kind: str, runs: int) -> None:
    name, instances, speedup = POLE_CASES[kind]
    if (missing := sitl_missing(kind)) is not None:
        print(f"{kind}: skipped: {missing}")
        return
    path = MISSION_DIR / f"{name}.yaml"
    traj = load_mission(path)
    field = ObstacleField(traj.obstacles)
    bare_dir = Path(tempfile.mkdtemp(prefix="formation-nopole-"))
    doc = yaml.safe_load(path.read_text())
    doc.pop("obstacles")
    bare = bare_dir / f"{name}.yaml"  # the same name: its CSVs are found alike
    bare.write_text(yaml.safe_dump(doc))
    print(f"\n{kind} (speed-up {speedup}), {name}\n")
    print(f"| run | exit (with / without) | nearest to the pole's margin per vehicle, estimate [m] | the same, truth "
          f"[m] | estimate's error, RMS / max [m] | time nearer than 1 m [s] | slot RMS {AWAY_M:g} m clear of it, "
          f"with / without [m] | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for run in range(runs):
        flights = []
        for m in (path, bare):
            tmp = Path(tempfile.mkdtemp(prefix="formation-pole-"))
            f = fly_formation(kind, m, instances, speedup, tmp, "--alt-offset", str(SITL_ALT_OFFSET_M[kind]))
            flights.append((f, tmp, per_vehicle(tmp, f.summary, name, field, traj.start_delay_s)))
        (w, wdir, wv), (b, bdir, bv) = flights
        near = ", ".join(f"{x[0]:.2f}" for x in wv)
        rms = ", ".join(f"{x[1]:.3f} / {y[1]:.3f}" for x, y in zip(wv, bv, strict=True))
        ratio = ", ".join(f"{x[1] / y[1]:.2f}" for x, y in zip(wv, bv, strict=True))
        truth = ", ".join(f"{x:.2f}" for x in w.truth_clearance_m)
        error = ", ".join(f"{r:.2f} / {m:.2f}" for r, m in w.estimate_error_m(w.summary))
        print(f"| {run + 1} | {w.rc} / {b.rc} | {near} | {truth} | {error} | "
              f"{w.summary.get('inside_separation_s', float('nan')):g} | {rms} | {ratio} |", flush=True)
        for f, tmp, _ in flights:
            if f.rc != 0:
                print(f"  exit {f.rc}: {f.summary.get('end_reason')}; logs in {tmp}")
            else:
                shutil.rmtree(tmp, ignore_errors=True)
    shutil.rmtree(bare_dir, ignore_errors=True)


if __name__ == "__main__":
    main()
