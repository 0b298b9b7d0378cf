"""What recording a flight costs the control loop: the same flight with the recording (flight.rrd and
flight.mcap), with ``--view web`` as well, and with neither (``--no-record``), in one run of this script.

Each is the circle at ``--rate 50`` against a standalone apf-sim in real time (``--connect``: paced by the
wall, as a real vehicle is, so that the latency means something), ``--duration`` s of tracking. Per flight:
the setpoints sent, the control loop's latency p99 (a position in, its setpoint out), apf-gcs's own CPU (its
process's user + system seconds over the flight's wall seconds, sampled with psutil), and its peak resident
memory.

    python benchmarks/perf/view_overhead.py [--duration 60] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

import psutil

CASES = {"no recording": ("--no-record",), "recording": (), "recording and --view web": ("--view", "web")}


def fly(extra: tuple[str, ...], duration: float) -> dict:
    from apf_gcs.testing.procs import free_udp_port

    with tempfile.TemporaryDirectory(prefix="apf-view-") as tmp:
        port = free_udp_port()
        sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                                "--speedup", "1", "--param", "SIM_EKF_S=1"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        cmd = [sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}", "--mission", "circle",
               "--rate", "50", "--duration", str(duration), "--set-failsafe-params", "--log-dir", tmp, "--quiet",
               "--json", *extra]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        ps = psutil.Process(proc.pid)
        cpu, rss = 0.0, 0
        while proc.poll() is None:
            try:
                t = ps.cpu_times()
                cpu, rss = t.user + t.system, max(rss, ps.memory_info().rss)
            except psutil.Error:
                break
            time.sleep(0.2)
        out, _ = proc.communicate()
        wall = time.monotonic() - t0
        sim.terminate()
        sim.wait(10)
        s = json.loads(out.strip().splitlines()[-1])
    return {"rc": proc.returncode, "sent": s.get("setpoints_sent"), "cpu_pct": 100.0 * cpu / wall,
            "rss_mb": rss / 2**20, "p99_ms": s.get("latency_ms_p99"), "rms": s.get("rms_error_m"),
            "dropped": (s.get("recording") or {}).get("dropped")}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--repeats", type=int, default=1)
    a = p.parse_args()
    print("| case | exit | setpoints sent | latency p99 (ms) | apf-gcs CPU, % of a core (median) | peak RSS (MB) | "
          "frames dropped | RMS |")
    print("|---|---|---|---|---|---|---|---|")
    for name, extra in CASES.items():
        runs = [fly(extra, a.duration) for _ in range(a.repeats)]
        r = runs[0]
        print(f"| {name} | {r['rc']} | {r['sent']} | {r['p99_ms']:.2f} | "
              f"{statistics.median(x['cpu_pct'] for x in runs):.1f} | {max(x['rss_mb'] for x in runs):.0f} | "
              f"{r['dropped']} | {r['rms']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
