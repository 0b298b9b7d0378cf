"""Memory over a long flight with the recording and ``--view web``: is apf-gcs's resident memory flat?

One flight of the circle at ``--rate 50`` against a standalone apf-sim in real time, ``--duration`` s of tracking
(30 minutes by default), with ``--view web`` (the relay serving the stream, its memory limit set) and the
recording (flight.rrd, flight.mcap). apf-gcs's resident memory is sampled every ``--every`` s; the table gives it
at each tenth of the flight, and the growth over the second half of the track, per 10 minutes: the slope of a
least-squares line through the samples taken while the flight's CSV still grew (after it, the flight draws its
figure, about 50 MB that is not the recording's).

    python benchmarks/perf/view_soak.py [--duration 1800] [--every 10]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil


def server_rss(child: psutil.Process) -> int:
    """The viewer server's resident bytes, or 0 for any other child (the rrd's compaction after the flight,
    ``rerun rrd optimize``, is a rerun process too; the server's Python launcher is not it)."""
    try:
        return child.memory_info().rss if "rerun" in child.name() and "--serve-web" in child.cmdline() else 0
    except psutil.Error:  # (gone since it was listed)
        return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1800.0, help="seconds of tracking")
    ap.add_argument("--every", type=float, default=10.0, help="seconds between samples")
    ap.add_argument("--no-view", action="store_true", help="the recording alone (no --view web)")
    args = ap.parse_args()
    from apf_gcs.testing.procs import free_udp_port

    samples: list[tuple[float, float]] = []
    server: list[tuple[float, float]] = []  # --view web's viewer server (Rerun's relay, a process of its own)
    tracking: list[bool] = []  # did the CSV grow since the sample before (the flight tracking)
    csv_size = 0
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
                size = sum(f.stat().st_size for f in Path(tmp).glob("*.csv"))
                tracking.append(size > csv_size)
                csv_size = size
                relay = sum(server_rss(c) for c in ps.children(recursive=True)) / 2**20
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
    flown = [(s, r) for s, r, on in zip(samples, server, tracking, strict=True) if on]
    end = flown[-1][0][0] if flown else 0.0
    half = [(s, r) for s, r in flown if s[0] >= end / 2]
    if len(half) >= 2:
        t, rss, srv = (np.array(x) for x in zip(*[(s[0], s[1], r[1]) for s, r in half], strict=True))
        fit, fit_srv = np.polyfit(t, rss, 1)[0] * 600.0, np.polyfit(t, srv, 1)[0] * 600.0
        print(f"second half of the track: {rss[0]:.0f} to {rss[-1]:.0f} MB, {fit:+.1f} MB per 10 minutes (its viewer "
              f"server {fit_srv:+.1f})")
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
