"""Offline landings at scale: ``--runs`` landings on a pad driving a 40 m circle
(the diameter of ArduCopter SITL's ship runs) at ``--speed``, each with its own
seed: a steady wind of ``--wind`` m/s from a random direction, gusts of
``--gust`` m/s, the pad a feed with σ = ``--pad-noise`` m of noise per axis,
``--latency`` s late, at 20 Hz. The rigid-body multirotor, the preview law in
attitude output, the flight's landing machine (``apf_gcs.tools.landing_sim``).
Local processes (``--workers``, one per core by default) or a Dask cluster
(``--dask tcp://HOST:8786``, the ``dask`` extra), as ``apf-gcs tune``.

    python benchmarks/studies/offline_landings.py [--runs 1000] [--speed 1] [--wind 2] [--gust 0.5] \\
        [--pad-noise 0.02] [--latency 0.05] [--workers N | --dask ADDRESS]

It prints the success rate (touched down on the pad, in truth, at most 0.5 m/s
vertically), the distribution of the truth's touchdown error and vertical
speed, the attempts, and every failure's reason.
"""

from __future__ import annotations

import argparse
import os
import random
import time
from collections import Counter

import numpy as np

from apf_gcs.core.mission import compile_mission
from apf_gcs.tools.landing_sim import LandingCase, land_offline
from apf_gcs.tools.tune import DaskPool, LocalPool


def pad(speed_m_s: float):
    return compile_mission({"name": "pad-40m", "start_m": [0.0, 0.0, 0.0], "speed_m_s": speed_m_s,
                            "duration_s": 1000.0,
                            "path": [{"circle": {"center_m": [20.0, 0.0], "turns": 8, "clockwise": True}}]})


def one(job: tuple[float, LandingCase]):
    speed, case = job
    return land_offline(pad(speed), case)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--wind", type=float, default=2.0)
    ap.add_argument("--gust", type=float, default=0.5)
    ap.add_argument("--pad-noise", type=float, default=0.02)
    ap.add_argument("--latency", type=float, default=0.05)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--dask", default=None)
    a = ap.parse_args()
    rng = random.Random(0)
    jobs = [(a.speed, LandingCase(wind_m_s=a.wind, wind_from_deg=rng.uniform(0.0, 360.0), gust_m_s=a.gust,
                                  pad_noise_m=a.pad_noise, latency_s=a.latency, seed=k)) for k in range(a.runs)]
    pool = DaskPool(a.dask) if a.dask else LocalPool(a.workers)
    where = f"Dask at {a.dask} ({pool.workers} workers)" if a.dask else f"{pool.workers} local processes"
    t0 = time.monotonic()
    try:
        runs = pool.map(jobs, lambda: None, fn=one)
    finally:
        pool.close()
    wall = time.monotonic() - t0
    ok = [r for r in runs if r.landed]
    err = np.array([r.error_m for r in runs if np.isfinite(r.error_m)])
    vz = np.array([-r.vertical_speed_m_s for r in runs if np.isfinite(r.vertical_speed_m_s)])
    print(f"{len(runs)} landings at {a.speed:g} m/s, wind {a.wind:g} m/s from random directions, gusts {a.gust:g} "
          f"m/s, pad noise {a.pad_noise:g} m, latency {a.latency * 1000:g} ms ({where}, {wall:.0f} s):")
    print(f"- landed on the pad: {len(ok)} of {len(runs)} ({100.0 * len(ok) / len(runs):.1f} %)")
    if len(err):
        print(f"- touchdown error (truth) [m]: median {np.median(err):.3f}, p95 {np.percentile(err, 95):.3f}, "
              f"max {err.max():.3f}")
        print(f"- vertical speed at touchdown [m/s]: median {np.median(vz):.2f}, p95 {np.percentile(vz, 95):.2f}, "
              f"max {vz.max():.2f}")
    print(f"- attempts: {dict(sorted(Counter(r.attempts for r in runs).items()))}")
    for why, n in Counter(f"{r.result}: {r.failure}" for r in runs if not r.landed).most_common():
        print(f"- not landed ({n}): {why}")


if __name__ == "__main__":
    main()
