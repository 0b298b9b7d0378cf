"""GPS-free flight across the feeds people have: the corners of a matrix of positioning feeds, on both SITLs.

Each corner is a feed of the second stand-in (``apf_gcs.testing.lps_standin``: its own process and MAVLink
link to the simulator's truth, Motive's y-up axes): latency 10 or 50 ms, 20 or 120 samples per vehicle
second, 1 or 10 mm of noise per axis, with the rigid body's attitude or none, and sent as it comes or in
bursts of three (samples held back, then sent together). ``--first`` flies the first stand-in
(``mocap.MocapStandin``: ENU with a yaw, no bursts) over the corners it has (latency, rate, noise). Each
flight is the circle from a cold boot with the documented parameter file (the delay parameter at its 20 ms),
``--duration`` s of tracking at ``--speedup``.

Per flight: exit code; the truth RMS (the target's horizontal distance from the simulator's truth over the
summary's window, each CSV row against the truth at the moment its position came in); apf-gcs's own RMS (in
the estimate); the estimate's median distance from the truth. A corner passes a run at exit 0 and truth RMS
at most ``--goal`` (0.15 m).

    python benchmarks/studies/indoor_matrix.py [--kinds ardupilot,px4] [--runs N] [--corners 0,5,...]
        [--first] [--speedup 5] [--duration 50] [--param NAME=VALUE ...] [--match-delay] [--json DIR --label NAME]
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.mocap import fly_indoors, fly_on_standin
from apf_gcs.testing.procs import free_udp_port, sitl_missing

INSTANCE = 6
AXES = {"latency_s": (0.01, 0.05), "rate_hz": (20.0, 120.0), "noise_m": (0.001, 0.01), "attitude": (True, False),
        "burst": (1, 3)}
FIRST_AXES = ("latency_s", "rate_hz", "noise_m")
DELAY_PARAM = {"ardupilot": "VISO_DELAY_MS", "px4": "EKF2_EV_DELAY"}  # the latency each autopilot allows for, ms


def corners(first: bool) -> list[dict]:
    names = FIRST_AXES if first else tuple(AXES)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*(AXES[n] for n in names))]


def label(c: dict) -> str:
    parts = [f"{c['latency_s'] * 1000:.0f} ms", f"{c['rate_hz']:.0f} Hz", f"{c['noise_m'] * 1000:.0f} mm"]
    if "attitude" in c:
        parts += ["attitude" if c["attitude"] else "no attitude", "bursts of 3" if c["burst"] > 1 else "steady"]
    return ", ".join(parts)


def fly(kind: str, c: dict, first: bool, speedup: int, duration: float, seed: int, params: dict) -> dict:
    flags = ("--duration", str(duration))
    with tempfile.TemporaryDirectory(prefix="apf-matrix-") as tmp:
        if first:
            f = fly_indoors(kind, Path(tmp), free_udp_port(), speedup, INSTANCE, *flags, seed=seed, params=params,
                            **c)
            rc, summary = f.rc, f.summary or {}
            rms_truth = None  # (the first stand-in's truth is paired by arrival: see apart)
            apart = f.apart_m or []
        else:
            standin = ("--latency", str(c["latency_s"]), "--rate", str(c["rate_hz"]), "--noise", str(c["noise_m"]),
                       "--burst", str(c["burst"]), "--seed", str(seed), *(() if c["attitude"] else ("--no-attitude",)))
            g = fly_on_standin(kind, Path(tmp), free_udp_port(), speedup, INSTANCE, *flags, standin=standin,
                               params=params)
            rc, summary, rms_truth, apart = g.rc, g.summary or {}, g.truth_rms_m, g.apart_m
    return {"rc": rc, "end": summary.get("end_reason"), "rms": summary.get("rms_error_m"),
            "rms_truth": rms_truth, "apart_median": statistics.median(apart) if apart else None}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kinds", default="ardupilot,px4")
    p.add_argument("--runs", type=int, default=1)
    p.add_argument("--corners", default=None, help="indices into the corner list (default: all)")
    p.add_argument("--first", action="store_true", help="the first stand-in (mocap.MocapStandin)")
    p.add_argument("--speedup", type=int, default=5)
    p.add_argument("--duration", type=float, default=50.0)
    p.add_argument("--goal", type=float, default=0.15)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="an autopilot parameter over the documented file (repeatable)")
    p.add_argument("--match-delay", action="store_true",
                   help="the delay parameter (VISO_DELAY_MS, EKF2_EV_DELAY) at each corner's latency, not at 20 ms")
    p.add_argument("--json", type=Path, metavar="DIR", help="the figures into DIR/indoor-matrix.json, under --label "
                   "(docs/indoors.md's tables: python -m apf_gcs.testing.tables --write)")
    p.add_argument("--label", default="documented", help="what this configuration is called in the tables")
    a = p.parse_args()
    try:
        params = {k: float(v) for k, v in (x.split("=", 1) for x in a.param)}
    except ValueError:
        p.error(f"--param: each is NAME=VALUE with a number for VALUE (given {a.param})")
    all_corners = corners(a.first)
    chosen = [int(i) for i in a.corners.split(",")] if a.corners else range(len(all_corners))
    print(f"| autopilot | # | feed | runs at exit 0 and truth RMS <= {a.goal:g} m | truth RMS (worst) | apf-gcs RMS "
          "(worst) | estimate from the truth (median of medians) |", flush=True)
    print("|---|---|---|---|---|---|---|", flush=True)
    failed = 0
    flown: list[dict] = []
    for kind in a.kinds.split(","):
        if (why := sitl_missing(kind)) is not None:
            print(f"{kind}: skipped ({why})", file=sys.stderr)
            continue
        for i in chosen:
            c = all_corners[i]
            t0 = time.monotonic()
            at = params | ({DELAY_PARAM[kind]: round(c["latency_s"] * 1000)} if a.match_delay else {})
            runs = [fly(kind, c, a.first, a.speedup, a.duration, seed, at) for seed in range(a.runs)]
            truth = [r["rms_truth"] if r["rms_truth"] is not None else r["rms"] for r in runs]
            ok = sum(r["rc"] == 0 and t is not None and t <= a.goal for r, t in zip(runs, truth, strict=True))
            failed += ok < len(runs)
            worst = max((t for t in truth if t is not None), default=float("nan"))
            rms = max((r["rms"] for r in runs if r["rms"] is not None), default=float("nan"))
            meds = [r["apart_median"] for r in runs if r["apart_median"] is not None]
            bad = "; ".join(sorted({f"exit {r['rc']}: {r['end']}" for r in runs if r["rc"] != 0}))
            print(f"| {kind} | {i} | {label(c)} | {ok}/{len(runs)}{f' ({bad})' if bad else ''} | {worst:.3f} | "
                  f"{rms:.3f} | {statistics.median(meds) if meds else float('nan'):.3f} |", flush=True)
            print(f"  ({time.monotonic() - t0:.0f} s)", file=sys.stderr, flush=True)
            flown.append({"kind": kind, "corner": i, "feed": label(c), "runs": runs, "truth_rms": truth,
                          "passed": ok})
    if a.json is not None and flown:
        from apf_gcs.testing.tables import save

        save("indoor-matrix", {"label": a.label, "stand_in": "first" if a.first else "second", "speedup": a.speedup,
                               "duration_s": a.duration, "goal_m": a.goal, "params": params,
                               "match_delay": a.match_delay, "corners": flown}, a.json, merge_key=a.label)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
