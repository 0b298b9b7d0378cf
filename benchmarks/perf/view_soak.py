"""Memory over a long flight with the recording and ``--view web``: is apf-gcs's resident memory flat?

One flight of the circle at ``--rate 50`` against a standalone apf-sim in real time, ``--duration`` s of tracking
(30 minutes by default), with ``--view web`` (the relay serving the stream, its memory limit set) and the
recording (flight.rrd, flight.mcap). apf-gcs's resident memory is sampled every ``--every`` s; the table gives it
at each tenth of the flight, and the growth over the second half, per 10 minutes.

    python benchmarks/perf/view_soak.py [--duration 1800] [--every 10]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

import psutil


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1800.0, help="seconds of tracking")
    ap.add_argument("--every", type=float, default=10.0, help="seconds between samples")
    ap.add_argument("--no-view", action="store_true", help="the recording alone (no --view web)")
    args = ap.parse_args()
    from apf_gcs.testing.procs import free_udp_port

    samples: list[tuple[float, float]] = []
    server: list[tuple[float, float]] = []  # --view web's viewer server (Rerun's relay, a process of its own)
    with tempfile.TemporaryDirectory(prefix="apf-soak-") as tmp:
        port = free_udp_port()
        sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                                "--speedup", "1", "--param", "SIM_EKF_S=1"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        view = () if args.no_view else ("--view", "web")
        proc = subprocess.Popen([sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}",
                                 "--mission", "circle", "--rate", "50", "--duration", str(args.duration),
                                 "--set-failsafe-params", "--log-dir", tmp, "--quiet", "--json", *view],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        ps, t0 = psutil.Process(proc.pid), time.monotonic()
        while proc.poll() is None:
            try:
                t = time.monotonic() - t0
                samples.append((t, ps.memory_info().rss / 2**20))
                relay = sum(c.memory_info().rss for c in ps.children(recursive=True) if "rerun" in c.name()) / 2**20
                server.append((t, relay))
                print(f"{t:.0f} s: {samples[-1][1]:.0f} MB, its viewer server {relay:.0f} MB", file=sys.stderr,
                      flush=True)
            except psutil.Error:
                break
            time.sleep(args.every)
        out, _ = proc.communicate(timeout=120)
        sim.terminate()
        sim.wait(10)
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    wall = samples[-1][0] if samples else 0.0
    print(f"exit {proc.returncode}, {summary.get('end_reason')}; {summary.get('setpoints_sent')} setpoints, latency "
          f"p99 {summary.get('latency_ms_p99')} ms; {len(samples)} samples over {wall:.0f} s; recording "
          f"{summary.get('recording')}")
    print("| wall s | apf-gcs RSS (MB) | its viewer server's RSS (MB) |\n|---|---|---|")
    for k in range(11):
        i = min(len(samples) - 1, round(k * (len(samples) - 1) / 10))
        print(f"| {samples[i][0]:.0f} | {samples[i][1]:.0f} | {server[i][1]:.0f} |")
    half = [s for s in samples if s[0] >= wall / 2]
    if len(half) >= 2:
        per_10min = (half[-1][1] - half[0][1]) / (half[-1][0] - half[0][0]) * 600.0
        print(f"second half: {half[0][1]:.0f} to {half[-1][1]:.0f} MB, {per_10min:+.1f} MB per 10 minutes")
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
