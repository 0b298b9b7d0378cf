"""How fast ``apf-gcs tune`` evaluates, and how the work divides across workers:
the same random search (no refinement) on one local process, on N local
processes, and on a Dask LocalCluster of N worker processes, in one run.

    python benchmarks/bench_tune.py [--mission rectangle] [--samples 48] [--workers 2] [--law preview]

One evaluation is one offline run of the whole mission (200 s of flight,
4001 control steps, AR Drone model, attitude output).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.core import options  # noqa: E402
from apf_gcs.tools import tune  # noqa: E402
from apf_gcs.tools.config import SimulateOptions  # noqa: E402
from apf_gcs.core.mission import load_mission  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", default="rectangle")
    ap.add_argument("--samples", type=int, default=48)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--law", default="preview")
    a = ap.parse_args()
    opts = options.from_values(SimulateOptions, {"law": a.law}, "simulate")
    problem = tune.problem_of(load_mission(MISSION_DIR / f"{a.mission}.yaml"), opts, "rms_error_m")
    rows = []
    for name, make in (("1 local process", lambda: tune.LocalPool(1)),
                       (f"{a.workers} local processes", lambda: tune.LocalPool(a.workers)),
                       (f"Dask LocalCluster, {a.workers} workers", None)):
        cluster = None
        if make is None:
            from distributed import LocalCluster

            cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            pool = tune.DaskPool(cluster.scheduler_address)
        else:
            pool = make()
        try:
            ev, wall = tune.tune(problem, "random", a.samples, 0, [0], pool, rng_seed=1)
        finally:
            pool.close()
            if cluster is not None:
                cluster.close()
        rows.append((name, ev.runs, wall))
    base = rows[0][1] / rows[0][2]
    print(f"| {a.mission}, law {a.law}, {a.samples + 1} runs each | runs | wall [s] | runs/s | speed-up |")
    print("|---|---:|---:|---:|---:|")
    for name, runs, wall in rows:
        print(f"| {name} | {runs} | {wall:.1f} | {runs / wall:.2f} | {runs / wall / base:.2f}x |")


if __name__ == "__main__":
    main()
