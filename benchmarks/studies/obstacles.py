"""Obstacles: the offline safety sweep, the pole on the circle offline, and on the real autopilots.

1. ``--runs N`` random scenes (apf_gcs.testing.scenes: 1-5 obstacles, a target driving through
   them at 0.3-3 m/s, wind, target noise and telemetry loss, four vehicle configurations), each
   judged: was a margin crossed, was the vehicle trapped (slow and over 1 m from a reachable
   target) for more than 10 s. Local processes (``--workers``) or a Dask cluster (``--dask``),
   as ``apf-gcs tune`` runs.
2. ``--pole``: circle_pole offline, each configuration with and without its pole: the smallest
   clearance, and the tracking RMS while the target is 2.5 m clear of the margin, over the
   obstacle-free run's RMS on the same rows.
3. ``--sitl``: the same on ArduCopter SITL and PX4 SIH from a cold boot, the clearance on the
   simulator's truth (apf_gcs.testing.obstacle_flights).

    python benchmarks/studies/obstacles.py [--runs 10000] [--workers 2] [--dask tcp://HOST:8786]
        [--pole] [--sitl] [--autopilots ardupilot,px4]
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from apf_gcs.core.mission import load_mission
from apf_gcs.core.obstacles import ObstacleField
from apf_gcs.testing.obstacle_flights import AWAY_M, fly
from apf_gcs.testing.procs import sitl_missing
from apf_gcs.testing.scenes import CONFIGS, Verdict, judge, scene
from apf_gcs.tools.offline import simulate
from apf_gcs.tools.tune import DaskPool, LocalPool

SITL_SPEEDUP = {"ardupilot": 10, "px4": 5}
SITL_INSTANCE = 9


def one(seed: int) -> Verdict:
    return judge(scene(seed))


def sweep(runs: int, pool, first_seed: int, models: set[str] | None = None) -> None:
    """Judge seeds first_seed.. (``models``: only the scenes of those models; a change to one model's
    parameters leaves the others' verdicts as they were, and the sweep's time is saved)."""
    t0 = time.perf_counter()
    seeds = [s for s in range(first_seed, first_seed + runs) if models is None or scene(s).config[0] in models]
    done = [0]

    def progress() -> None:
        done[0] += 1
        if done[0] % 500 == 0:
            print(f"  {done[0]} of {len(seeds)}", file=sys.stderr, flush=True)

    verdicts = pool.map(seeds, progress, fn=one)
    wall = time.perf_counter() - t0
    which = f", the {', '.join(sorted(models))} scenes" if models is not None else ""
    print(f"\n{len(seeds)} random scenes (seeds {first_seed}..{first_seed + runs - 1}{which}), {pool.workers} "
          f"workers, {wall:.0f} s ({wall / max(1, len(seeds)) * pool.workers:.2f} s per run per worker)\n")
    print("| configuration | runs | margin crossed | trapped > 10 s | smallest clearance (m) | median RMS (m) |")
    print("|---|---|---|---|---|---|")
    by = collections.defaultdict(list)
    for v in verdicts:
        by[v.config].append(v)
    for config in CONFIGS:
        vs = by.get(config, [])
        if not vs:
            continue
        crossed = sum(v.inside_s > 0 or v.min_clearance_m < 0 for v in vs)
        trapped = sum(v.trapped_s > 10.0 for v in vs)
        print(f"| {' / '.join(config)} | {len(vs)} | {crossed} | {trapped} | "
              f"{min(v.min_clearance_m for v in vs):.3f} | {statistics.median(v.rms_error_m for v in vs):.3f} |")
    for v in verdicts:
        if not v.ok:
            print(f"failed: {v}")


def pole_offline() -> None:
    traj = load_mission("circle_pole")
    field = ObstacleField(traj.obstacles)
    print("\ncircle_pole offline (the whole mission, 200 s)\n")
    print("| configuration | smallest clearance (m) | RMS away, with / without the pole (m) | ratio |")
    print("|---|---|---|---|")
    for model, law, output in CONFIGS:
        runs = [simulate(traj, model=model, law=law, output=output, ignore_obstacles=ignore).log
                for ignore in (False, True)]
        target = runs[0][:, 1:4]
        away = (runs[0][:, 0] >= traj.start_delay_s) & np.array([field.clearance_m(tuple(p)) > AWAY_M
                                                                  for p in target])
        rms = [float(np.sqrt(np.mean(log[away, -1] ** 2))) for log in runs]
        clearance = min(field.clearance_m(tuple(p)) for p in runs[0][:, 7:10])
        print(f"| {' / '.join((model, law, output))} | {clearance:.3f} | {rms[0]:.4f} / {rms[1]:.4f} | "
              f"{rms[0] / rms[1]:.2f} |")


def pole_sitl(kinds: list[str]) -> None:
    print("\ncircle_pole on the real autopilots (the whole mission: six passes of the pole; a cold boot, the "
          "defaults)\n")
    print("| autopilot | exit | smallest clearance, estimate / truth (m) | time inside (s) | RMS away, with / "
          "without the pole (m) | ratio |")
    print("|---|---|---|---|---|---|")
    for kind in kinds:
        if (why := sitl_missing(kind)) is not None:
            print(f"| {kind} | skipped: {why} |")
            continue
        flights = []
        for mission in ("circle_pole", "circle"):
            with tempfile.TemporaryDirectory() as tmp:
                flights.append(fly(kind, Path(tmp), mission, SITL_SPEEDUP[kind], SITL_INSTANCE,
                                   judged_by="circle_pole"))
        with_, without = flights
        seen = with_.summary.get("obstacles", {})
        print(f"| {kind} | {with_.rc} / {without.rc} | {seen.get('min_clearance_m', float('nan')):.3f} / "
              f"{with_.truth_clearance_m:.3f} | {seen.get('inside_margin_s', float('nan')):.2f} | "
              f"{with_.rms_away_m:.4f} / {without.rms_away_m:.4f} | {with_.rms_away_m / without.rms_away_m:.2f} |",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=0, help="random scenes to judge (the goal: 10000)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--models", default=None, help="judge only these models' scenes (comma-separated: "
                    f"{', '.join(sorted({c[0] for c in CONFIGS}))}; default: all)")
    ap.add_argument("--dask", default=None, help="a Dask scheduler's address (tcp://HOST:8786)")
    ap.add_argument("--pole", action="store_true", help="circle_pole offline, with and without its pole")
    ap.add_argument("--sitl", action="store_true", help="circle_pole on ArduCopter SITL and PX4 SIH")
    ap.add_argument("--autopilots", default="ardupilot,px4")
    args = ap.parse_args()
    models = set(args.models.split(",")) if args.models else None
    if models is not None and not models <= {c[0] for c in CONFIGS}:
        ap.error(f"--models: unknown model in {args.models!r} (known: {', '.join(sorted({c[0] for c in CONFIGS}))})")
    if args.runs:
        pool = DaskPool(args.dask) if args.dask else LocalPool(args.workers)
        try:
            sweep(args.runs, pool, args.first_seed, models)
        finally:
            pool.close()
    if args.pole:
        pole_offline()
    if args.sitl:
        pole_sitl(args.autopilots.split(","))


if __name__ == "__main__":
    main()
