"""Benchmark of apf-sim (issue 3's performance target).

    python benchmarks/perf/bench_sim.py [--speedup 20] [--hz 50] [--seconds 10] [--repeats 3] [--json DIR]

Starts apf-sim as a process, asks for LOCAL_POSITION_NED and ATTITUDE at
--hz of sim time, and measures over --seconds of wall time: the messages per
wall second received, the rate error against --hz x --speedup, and the CPU
the simulator used (utime + stime from /proc, as a fraction of one core).
Medians over --repeats runs. ``--json DIR`` writes DIR/simulator.json (docs/performance.md's table).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from apf_gcs.mavlink.dialect import connect, mavutil  # noqa: E402

from apf_gcs.testing.procs import cpu_s  # noqa: E402
from apf_gcs.testing.tables import save  # noqa: E402

mavlink = mavutil.mavlink


def one_run(speedup: float, hz: float, seconds: float) -> dict:
    conn = connect("udpin:127.0.0.1:0", source_system=255)
    port = conn.port.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--speedup", str(speedup), "--param", "SIM_EKF_S=0"],  # positions from the start
                            stderr=subprocess.DEVNULL)
    try:
        if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is None:
            raise SystemExit("apf-sim sent no heartbeat")
        for msgid in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 1e6 / hz, 0, 0, 0, 0, 0)
        time.sleep(1.0)
        while conn.recv_msg() is not None:
            pass
        counts = {"LOCAL_POSITION_NED": 0, "ATTITUDE": 0}
        stamps = {k: [] for k in counts}
        c0, w0 = cpu_s(proc.pid), time.monotonic()
        while time.monotonic() - w0 < seconds:
            m = conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() in counts:
                counts[m.get_type()] += 1
                stamps[m.get_type()].append(m.time_boot_ms)
        wall = time.monotonic() - w0
        cpu = (cpu_s(proc.pid) - c0) / wall
    finally:
        proc.terminate()
        proc.wait(10)
        conn.close()
    want = hz * speedup
    per_msg = {k: counts[k] / wall for k in counts}
    sim_rate = {k: (len(v) - 1) / ((v[-1] - v[0]) / 1000) for k, v in stamps.items()}
    return {
        "msgs_per_wall_s": sum(per_msg.values()),
        "rate_error_pct": max(abs(r - want) / want * 100 for r in per_msg.values()),
        "sim_time_rate_error_pct": max(abs(r - hz) / hz * 100 for r in sim_rate.values()),
        "cpu_core_fraction": cpu,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=float, default=20)
    ap.add_argument("--hz", type=float, default=50)
    ap.add_argument("--seconds", type=float, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, help="write DIR/simulator.json (docs/performance.md's table)")
    a = ap.parse_args()
    runs = [one_run(a.speedup, a.hz, a.seconds) for _ in range(a.repeats)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    if a.json is not None:
        save("simulator", {**med, "wanted_msgs_per_wall_s": 2 * a.hz * a.speedup, "speedup": a.speedup,
                           "hz": a.hz, "seconds": a.seconds, "repeats": a.repeats}, a.json)
    print(f"apf-sim --speedup {a.speedup:g}, position + attitude at {a.hz:g} Hz sim time "
          f"(target {2 * a.hz * a.speedup:.0f} msg/s wall), medians of {a.repeats}:")
    print(f"  received         {med['msgs_per_wall_s']:.0f} msg/s of wall time")
    print(f"  rate error       {med['rate_error_pct']:.2f} % (wall), {med['sim_time_rate_error_pct']:.2f} % (sim time)"
          " (target < 5 %)")
    print(f"  simulator CPU    {med['cpu_core_fraction'] * 100:.1f} % of one core (target < 50 %)")


if __name__ == "__main__":
    main()
