"""Strangers on apf-gcs's listening socket: its CPU and setpoint latency with and
without 2,000 other local ports spraying it with MAVLink (a spoofed heartbeat
of the vehicle's own sysid) for the whole flight.

    python benchmarks/strangers.py [--ports 2000] [--rate 2000] [--speedup 5] [--duration 60]

apf-gcs listens (``--connect udpin:``); apf-sim sends to it. Once the vehicle's
peer is pinned the socket is connect()-ed to it, so the kernel drops the
strangers' datagrams before apf-gcs sees them.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import cpu_s, free_udp_port  # noqa: E402


def spray(port: int, n_ports: int, rate: float, stop: threading.Event, sent: list[int]) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as m2

    enc = m2.MAVLink(None, 1, 1)
    frame = enc.heartbeat_encode(2, 3, 1, 0, 4).pack(enc)  # "STABILIZE", from the vehicle's sysid
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n_ports)]
    k = 0
    t0 = time.monotonic()
    while not stop.is_set():
        socks[k % n_ports].sendto(frame, ("127.0.0.1", port))
        k += 1
        wait = t0 + k / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    sent.append(k)
    for s in socks:
        s.close()


def flight(a, strangers: bool) -> dict:
    port = free_udp_port()
    sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup",
                            f"{a.speedup:g}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    stop, sent = threading.Event(), []
    with tempfile.TemporaryDirectory() as logs:
        gcs = subprocess.Popen([sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}",
                                "--set-failsafe-params",
                                "--mission",
                                str(MISSION_DIR / "circle.yaml"), "--speedup", f"{a.speedup:g}", "--duration",
                                f"{a.duration:g}", "--log-dir", logs, "--quiet", "--json"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        csv = Path(logs) / "circle.csv"
        while gcs.poll() is None and (not csv.exists() or csv.read_text().count("\n") < 40):
            time.sleep(0.1)
        sprayer = threading.Thread(target=spray, args=(port, a.ports, a.rate, stop, sent), daemon=True)
        if strangers:
            sprayer.start()
        c0, w0 = cpu_s(gcs.pid), time.monotonic()
        c1 = c0
        while gcs.poll() is None:
            c1 = cpu_s(gcs.pid) or c1
            w1 = time.monotonic()
            time.sleep(0.2)
        out, _ = gcs.communicate()
        stop.set()
        if strangers:
            sprayer.join()
    sim.terminate()
    sim.wait(10)
    s = json.loads(out.strip().splitlines()[-1])
    s["cpu_percent"] = 100.0 * ((c1 or 0) - (c0 or 0)) / max(1e-9, w1 - w0)
    s["stranger_datagrams_sent"] = sent[0] if sent else 0
    return s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ports", type=int, default=2000)
    ap.add_argument("--rate", type=float, default=2000.0, help="stranger datagrams per second, all ports together")
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--duration", type=float, default=60.0)
    a = ap.parse_args()
    print("| strangers | exit | end | apf-gcs CPU [%] | latency median / p99 [ms] | sent to it | seen by apf-gcs |")
    print("|---|---:|---|---:|---|---:|---:|")
    for strangers in (False, True):
        s = flight(a, strangers)
        seen = s["link_stats"].get("ignored_stranger_datagrams", 0) + s["link_stats"].get("ignored_foreign_frames", 0)
        print(f"| {f'{a.ports} ports' if strangers else 'none'} | {s['exit_code']} | {s['end_reason']} | "
              f"{s['cpu_percent']:.1f} | {s['latency_ms_median']:.3f} / {s['latency_ms_p99']:.3f} | "
              f"{s['stranger_datagrams_sent']} | {seen} |", flush=True)


if __name__ == "__main__":
    main()
