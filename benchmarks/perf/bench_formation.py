"""Benchmark of the offline formation loop for N = 1...64 vehicles (issue 21's scale).

    python benchmarks/perf/bench_formation.py [--sizes 1,2,4,8,16,32,64] [--seconds 10] [--repeats 3] [--json]

N vehicles on a square grid of slots 2 m apart about the circle's target (ENU frame), each with
every other as an obstacle: the separation is O(N^2) per control period, the models O(N). Per N,
the median over repeats of the wall time per simulated second, per vehicle and per control
period; the last column is each N's time over N = 1's, divided by N (1.0: linear in N).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

from apf_gcs.core.formation import FormationParams
from apf_gcs.core.mission import load_mission
from apf_gcs.tools.formation_sim import simulate_formation


def grid(n: int, spacing_m: float = 2.0) -> list[tuple[float, float, float]]:
    side = math.ceil(math.sqrt(n))
    return [((i % side - (side - 1) / 2) * spacing_m, (i // side - (side - 1) / 2) * spacing_m, 0.0) for i in range(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,2,4,8,16,32,64")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    traj = load_mission("circle")
    params = FormationParams(frame="enu", min_separation_m=1.0)
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        walls, seps = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = simulate_formation(traj, grid(n), params, duration_s=args.seconds)
            walls.append(time.perf_counter() - t0)
            seps.append(res.summary()["min_separation_m"])
        wall = statistics.median(walls)
        periods = len(res.t_s)
        rows.append({"vehicles": n, "wall_s_per_sim_s": wall / args.seconds,
                     "ms_per_vehicle_period": 1000 * wall / (n * periods), "min_separation_m": min(seps)})
    base = rows[0]["wall_s_per_sim_s"] / rows[0]["vehicles"]
    for r in rows:
        r["per_vehicle_over_first"] = r["wall_s_per_sim_s"] / r["vehicles"] / base
    if args.json:
        print(json.dumps(rows))
        return
    print(f"offline formation loop, {args.seconds:g} s of the circle per run, median of {args.repeats}\n")
    print("| vehicles | wall s per simulated s | ms per vehicle per control period | nearest two (m) | "
          "per vehicle, over N = first |")
    print("|---|---|---|---|---|")
    for r in rows:
        nearest = f"{r['min_separation_m']:.2f}" if math.isfinite(r["min_separation_m"]) else "(one vehicle)"
        print(f"| {r['vehicles']} | {r['wall_s_per_sim_s']:.3f} | {r['ms_per_vehicle_period']:.2f} | {nearest} | "
              f"{r['per_vehicle_over_first']:.2f} |")


if __name__ == "__main__":
    main()
