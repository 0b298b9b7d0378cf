"""The offline formation sweep: random formations that assemble from their homes and turn sharp corners
(``apf_gcs.testing.formation_scenes``: 2-5 slots, homes along, across, close, scattered or under the
slots, polylines turning 60-150 deg), each judged on the nearest two vehicles against the minimum
separation. Local processes (``--workers``) or a Dask cluster (``--dask``), as ``apf-gcs tune`` runs.

    python benchmarks/studies/formation_sweep.py [--runs 10000] [--first-seed 0] [--workers 2] [--dask ADDRESS]
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import time

from apf_gcs.testing.formation_scenes import HOMES, FormationVerdict, formation_scene, judge_formation
from apf_gcs.tools.tune import DaskPool, LocalPool


def one(seed: int) -> FormationVerdict:
    return judge_formation(formation_scene(seed))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dask", default=None, help="a Dask scheduler's address (tcp://HOST:8786)")
    a = ap.parse_args()
    pool = DaskPool(a.dask) if a.dask else LocalPool(a.workers)
    seeds = list(range(a.first_seed, a.first_seed + a.runs))
    done = [0]

    def progress() -> None:
        done[0] += 1
        if done[0] % 500 == 0:
            print(f"  {done[0]} of {len(seeds)}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    try:
        verdicts = pool.map(seeds, progress, fn=one)
    finally:
        pool.close()
    wall = time.perf_counter() - t0
    print(f"\n{len(seeds)} random formations (seeds {seeds[0]}..{seeds[-1]}), {pool.workers} workers, {wall:.0f} s\n")
    print("| homes | runs | nearer than the minimum | nearest two (m) | median worst slot RMS (m) |")
    print("|---|---|---|---|---|")
    by = collections.defaultdict(list)
    for v in verdicts:
        by[v.homes].append(v)
    for homes in HOMES:
        vs = by.get(homes, [])
        if vs:
            print(f"| {homes} | {len(vs)} | {sum(not v.ok for v in vs)} | {min(v.min_separation_m for v in vs):.3f} | "
                  f"{statistics.median(v.slot_rms_m for v in vs):.3f} |")
    for v in verdicts:
        if not v.ok:
            print(f"failed: {v}")


if __name__ == "__main__":
    main()
