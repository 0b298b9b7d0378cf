"""Benchmark of the tracking core (issue 2's performance targets).

    python benchmarks/perf/bench_core.py [--repeats N] [--json DIR]

Medians over repeats, all measured in this one run:
* one law evaluation (target <= 20 us);
* one 200 s offline scenario at a 0.01 s model step, 0.05 s control (target <= 0.5 s);
* a sweep of 256 parameter sets over a 200 s scenario, vectorised (target <= 5 s);
* what a learned policy adds to a period (``--law learned:``: its inputs, a 12-32-32-3 MLP of 1,571 weights and
  its net), and with the paper's law as its teacher (target <= 50 us).

``--json DIR`` writes DIR/core.json, which docs/performance.md's table is written from.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path


import numpy as np  # noqa: E402

from apf_gcs.core.law import LawParams, VehicleScales, track  # noqa: E402
from apf_gcs.core.mission import load_mission  # noqa: E402
from apf_gcs.testing.tables import save  # noqa: E402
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


def bench_policy(n: int = 20000) -> float:
    """What a learned policy adds to each period (``--law learned:``): its inputs, its MLP (12-32-32-3, tanh:
    1,571 weights) and its net's checks, us (the teacher law's own step is ``bench_law``'s)."""
    from apf_gcs.core.learned import FEATURES, Policy, SafetyNet

    rng = np.random.default_rng(2)
    k = len(FEATURES)
    policy = Policy("paper", "tanh", (rng.normal(size=(k, 32)) * 0.1, rng.normal(size=(32, 32)) * 0.1,
                    rng.normal(size=(32, 3)) * 0.1), (np.zeros(32), np.zeros(32), np.zeros(3)), np.zeros(k),
                    np.ones(k), np.full(k, -1e3), np.full(k, 1e3), 10.0)
    net = SafetyNet(policy)
    t0 = time.perf_counter()
    for i in range(n):
        x = net.features(0.05 * i, (0.1, 0.2, 1.0), (0.3, 0.0, 0.0), (0.5, 0.4, 1.0), (0.7, 0.0, 0.0), None)
        net.choose(0.05 * i, x, 0.3, False)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, help="write DIR/core.json (docs/performance.md's table)")
    args = ap.parse_args()
    traj = load_mission(MISSION)
    sweep = [LawParams(v_max_m_s=v, k_yaw=k, k_vh=h, dead_zone_m=r)
             for v in (0.7, 1.4, 2.1, 3.78) for k in (0.5, 1.0, 1.5, 2.0)
             for h in (0.1, 0.5, 1.0, 1.5) for r in (0.0, 0.1, 0.25, 0.5)]
    assert len(sweep) == 256
    law_us, single_s, sweep_s, policy_us = [], [], [], []
    for _ in range(args.repeats):
        law_us.append(bench_law())
        policy_us.append(bench_policy())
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
        "policy_us_median": statistics.median(policy_us),
        "repeats": args.repeats,
    }
    if args.json is not None:
        save("core", result, args.json)
    print(f"law evaluation:        {result['law_eval_us_median']:.2f} us (target <= 20 us)")
    print(f"200 s scenario:        {result['scenario_200s_wall_s_median']:.3f} s wall, "
          f"{result['scenario_realtime_factor']:.0f}x real time (target <= 0.5 s)")
    print(f"256-run sweep, 200 s:  {result['sweep_256x200s_wall_s_median']:.2f} s wall (target <= 5 s)")
    both = result["law_eval_us_median"] + result["policy_us_median"]
    print(f"learned policy:        +{result['policy_us_median']:.1f} us a period (its inputs, MLP and net); with "
          f"the paper's law as its teacher {both:.1f} us (target <= 50 us)")
    print(f"(medians of {args.repeats} repeats)")


if __name__ == "__main__":
    main()
