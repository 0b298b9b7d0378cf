"""Benchmark of the tracking core (issue 2's performance targets).

    python benchmarks/bench_core.py [--repeats N] [--json]

Medians over repeats, all measured in this one run:
* one law evaluation (target <= 20 us);
* one 200 s offline scenario at a 0.01 s model step, 0.05 s control (target <= 0.5 s);
* a sweep of 256 parameter sets over a 200 s scenario, vectorised (target <= 5 s);
* one step of the preview law alone, and with a learned policy flying behind its net (``--law learned:``: a
  12-32-32-3 MLP, 1,571 weights; target <= 50 us), and their ratio.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


import numpy as np  # noqa: E402

from apf_gcs.core.law import LawParams, VehicleScales, track  # noqa: E402
from apf_gcs.core.mission import load_mission  # noqa: E402
from apf_gcs.tools.offline import simulate, simulate_batch  # noqa: E402

MISSION = Path(__file__).resolve().parents[2] / "missions" / "rectangle.yaml"


def bench_law(n: int = 20000) -> float:
    p, s = LawParams(), VehicleScales()
    rng = np.random.default_rng(1)
    cases = [(tuple(rng.uniform(-5, 5, 3)), float(rng.uniform(-3, 3)), tuple(rng.uniform(-5, 5, 3)),
              tuple(rng.uniform(-1, 1, 3))) for _ in range(256)]
    t0 = time.perf_counter()
    for i in range(n):
        c = cases[i & 255]
        track(c[0], c[1], c[2], c[3], p, s)
    return (time.perf_counter() - t0) / n * 1e6


def bench_tracking_law(n: int = 5000, learned: bool = False) -> float:
    """One TrackingLaw step (the preview law on a known target), with or without a learned policy: us."""
    from apf_gcs.core.learned import FEATURES, Policy, SafetyNet
    from apf_gcs.core.preview import PreviewParams, TrackingLaw

    rng = np.random.default_rng(2)
    k = len(FEATURES)
    policy = Policy("preview", "tanh", (rng.normal(size=(k, 32)) * 0.1, rng.normal(size=(32, 32)) * 0.1,
                    rng.normal(size=(32, 3)) * 0.1), (np.zeros(32), np.zeros(32), np.zeros(3)), np.zeros(k),
                    np.ones(k), np.full(k, -1e3), np.full(k, 1e3), 10.0)
    law = TrackingLaw("preview", LawParams(), PreviewParams(), VehicleScales(),
                      net=SafetyNet(policy) if learned else None)
    traj = load_mission(MISSION)
    t0 = time.perf_counter()
    for i in range(n):
        t = 20.0 + 0.05 * i
        tgt, tgt_v = traj.at(t)
        law(t, (0.5, 0.4, 1.0), (0.1, 0.0, 0.0), 0.3, tgt, tgt_v, lambda dt, t=t: traj.at(t + dt))
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    traj = load_mission(MISSION)
    sweep = [LawParams(v_max_m_s=v, k_yaw=k, k_vh=h, dead_zone_m=r)
             for v in (0.7, 1.4, 2.1, 3.78) for k in (0.5, 1.0, 1.5, 2.0)
             for h in (0.1, 0.5, 1.0, 1.5) for r in (0.0, 0.1, 0.25, 0.5)]
    assert len(sweep) == 256
    law_us, single_s, sweep_s, preview_us, learned_us = [], [], [], [], []
    for _ in range(args.repeats):
        law_us.append(bench_law())
        preview_us.append(bench_tracking_law())
        learned_us.append(bench_tracking_law(learned=True))
        t0 = time.perf_counter()
        simulate(traj, model_step_s=0.01)
        single_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate_batch(traj, sweep, model_step_s=0.01)
        sweep_s.append(time.perf_counter() - t0)
    result = {
        "law_eval_us_median": statistics.median(law_us),
        "scenario_200s_wall_s_median": statistics.median(single_s),
        "scenario_realtime_factor": traj.duration_s / statistics.median(single_s),
        "sweep_256x200s_wall_s_median": statistics.median(sweep_s),
        "preview_step_us_median": statistics.median(preview_us),
        "learned_step_us_median": statistics.median(learned_us),
        "repeats": args.repeats,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"law evaluation:        {result['law_eval_us_median']:.2f} us (target <= 20 us)")
        print(f"200 s scenario:        {result['scenario_200s_wall_s_median']:.3f} s wall, "
              f"{result['scenario_realtime_factor']:.0f}x real time (target <= 0.5 s)")
        print(f"256-run sweep, 200 s:  {result['sweep_256x200s_wall_s_median']:.2f} s wall (target <= 5 s)")
        print(f"preview law step:      {result['preview_step_us_median']:.1f} us (the mission's look-ahead included)")
        print(f"learned policy step:   {result['learned_step_us_median']:.1f} us with its teacher and net, "
              f"{result['learned_step_us_median'] / result['preview_step_us_median']:.2f}x (target <= 50 us)")
        print(f"(medians of {args.repeats} repeats)")


if __name__ == "__main__":
    main()
