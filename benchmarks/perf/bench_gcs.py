"""Benchmark of apf-gcs against apf-sim on loopback (issue 4's targets).

    python benchmarks/perf/bench_gcs.py [--rate 50] [--seconds 30] [--repeats 5] [--output velocity] [--json DIR]

Each repeat starts apf-sim (real time) and apf-gcs (--connect, so apf-gcs has
no child process) and tracks the circle for --seconds at --rate Hz. From the
flight's own CSV: the latency from a LOCAL_POSITION_NED arriving to the
setpoint that uses it leaving (median, p99), and the loop-period jitter (p99 of
|period - 1/rate|). From /proc: the CPU apf-gcs used while tracking, as a
fraction of one core. Medians over the repeats. ``--json DIR`` writes the output's figures into
DIR/controller.json (docs/performance.md's table: run it once for each output).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from apf_gcs.testing.procs import cpu_s, free_udp_port  # noqa: E402

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
from apf_gcs.testing.tables import save  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]


def one_run(rate: float, seconds: float, output: str) -> dict:
    port = free_udp_port()
    logs = Path(tempfile.mkdtemp(prefix="bench-gcs-"))
    # ready at once: the boot, pre-arm and EKF start-up would add 43 s of real time to each repeat
    simp = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--start-yaw", "90", "--param", "SIM_BOOT_S=0", "--param", "SIM_PREARM_S=0",
                             "--param", "SIM_EKF_S=0"],
                            stderr=subprocess.DEVNULL)
    gcs = subprocess.Popen([sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}",
                            "--set-failsafe-params",
                            "--mission",
                            str(MISSION_DIR / "circle.yaml"), "--rate", str(rate), "--duration", str(seconds),
                            "--output", output, "--log-dir", str(logs), "--quiet"], stdout=subprocess.DEVNULL)
    samples = []
    try:
        while gcs.poll() is None:
            c = cpu_s(gcs.pid)
            if c is not None:
                samples.append((time.monotonic(), c))
            time.sleep(0.25)
    finally:
        simp.terminate()
        simp.wait(10)
    with open(logs / "circle.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    lat = np.array([float(r["rx_to_tx_ms"]) for r in rows])
    tx = np.array([float(r["tx_mono_s"]) for r in rows])
    period_err_ms = np.abs(np.diff(tx) * 1000.0 - 1000.0 / rate)
    t_start, t_end = tx[0] + 1.0, tx[-1]
    window = [(t, c) for t, c in samples if t_start <= t <= t_end]
    cpu = (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0]) if len(window) > 2 else float("nan")
    return {
        "latency_ms_median": float(np.median(lat)),
        "latency_ms_p99": float(np.percentile(lat, 99)),
        "jitter_ms_p99": float(np.percentile(period_err_ms, 99)),
        "jitter_ms_median": float(np.median(period_err_ms)),
        "loop_hz": float((len(tx) - 1) / (tx[-1] - tx[0])),
        "cpu_core_fraction": cpu,
        "steps": len(rows),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--output", choices=("velocity", "attitude"), default="velocity")
    ap.add_argument("--json", type=Path, help="write this output's figures into DIR/controller.json")
    a = ap.parse_args()
    runs = [one_run(a.rate, a.seconds, a.output) for _ in range(a.repeats)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    if a.json is not None:
        save("controller", {**med, "rate_hz": a.rate, "seconds": a.seconds, "repeats": a.repeats}, a.json,
             merge_key=a.output)
    print(f"apf-gcs at {a.rate:g} Hz ({a.output}) against apf-sim in real time, {a.seconds:g} s, "
          f"medians of {a.repeats}:")
    print(f"  latency LOCAL_POSITION_NED -> setpoint  median {med['latency_ms_median']:.3f} ms, "
          f"p99 {med['latency_ms_p99']:.3f} ms (targets 1 ms, 3 ms)")
    print(f"  loop-period jitter                      median {med['jitter_ms_median']:.3f} ms, "
          f"p99 {med['jitter_ms_p99']:.3f} ms (target p99 2 ms); loop {med['loop_hz']:.2f} Hz")
    print(f"  apf-gcs CPU                             {med['cpu_core_fraction'] * 100:.1f} % of one core "
          "(target < 15 %)")


if __name__ == "__main__":
    main()
