"""Flights through a lossy, delayed link: apf-gcs -> apf_sim.faultproxy -> apf-sim.

    python benchmarks/lossy_link.py [--flights 10] [--loss 0.2] [--delay-ms 100] [--jitter-ms 50]
                                    [--mission circle] [--speedup 2] [--duration 60]

Each flight has its own proxy seed. Prints how many flights started (took off)
and finished (exit 0), each flight's RMS error and the proxy's counts, then
the median RMS against one flight of the same mission with no faults.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR  # noqa: E402
ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import free_udp_port  # noqa: E402


def fly(mission: Path, speedup: float, duration: float, faults: list[str], seed: int) -> tuple[int, dict, dict]:
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpin:127.0.0.1:{sim_port}",
                            "--speedup", f"{speedup:g}", "--seed", str(seed)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    proxy = subprocess.Popen([sys.executable, "-m", "apf_sim.faultproxy", "--listen", f"127.0.0.1:{proxy_port}",
                              "--forward", f"127.0.0.1:{sim_port}", "--seed", str(seed), *faults],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proxy.stdout is not None and proxy.stdout.readline().startswith("faultproxy: ready")
    try:
        with tempfile.TemporaryDirectory() as logs:
            r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", f"udpout:127.0.0.1:{proxy_port}",
                                "--set-failsafe-params",
                                
                                "--paper", "--mission", str(mission), "--speedup", f"{speedup:g}",
                                "--duration", f"{duration:g}",
                                "--log-dir", logs, "--quiet", "--json"], capture_output=True, text=True, timeout=900)
            summary = json.loads(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else {}
    finally:
        proxy.terminate()
        _, err = proxy.communicate(timeout=10)
        sim.terminate()
        sim.wait(10)
    stats = next((json.loads(ln.split("stats ", 1)[1]) for ln in err.splitlines() if "stats " in ln), {})
    return r.returncode, summary, stats


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--loss", type=float, default=0.2)
    ap.add_argument("--delay-ms", type=float, default=100.0)
    ap.add_argument("--jitter-ms", type=float, default=50.0)
    ap.add_argument("--mission", default="circle")
    ap.add_argument("--speedup", type=float, default=2.0)
    ap.add_argument("--duration", type=float, default=60.0)
    a = ap.parse_args()
    mission = MISSION_DIR / f"{a.mission}.yaml"
    faults = ["--loss", f"{a.loss:g}", "--delay-ms", f"{a.delay_ms:g}", "--jitter-ms", f"{a.jitter_ms:g}"]
    rc, clean, _ = fly(mission, a.speedup, a.duration, [], 0)
    print(f"no faults: exit {rc}, RMS {clean.get('rms_error_m', float('nan')):.3f} m")
    print(f"faults: {' '.join(faults)}; {a.mission}, --speedup {a.speedup:g}, --duration {a.duration:g}")
    print("| flight | exit | end | RMS [m] | up lost / in | down lost / in | commands re-sent |")
    print("|---:|---:|---|---:|---|---|---:|")
    started = finished = 0
    rms = []
    for k in range(a.flights):
        rc, s, p = fly(mission, a.speedup, a.duration, faults, k + 1)
        started += int(s.get("steps", 0) > 0)
        finished += int(rc == 0)
        if "rms_error_m" in s:
            rms.append(s["rms_error_m"])
        resent = s.get("flight_stats", {}).get("commands_resent", 0)
        print(f"| {k + 1} | {rc} | {s.get('end_reason', '?')} | {s.get('rms_error_m', float('nan')):.3f} | "
              f"{p.get('up_lost', 0)} / {p.get('up_in', 0)} | {p.get('down_lost', 0)} / {p.get('down_in', 0)} | "
              f"{resent} |", flush=True)
    med = statistics.median(rms) if rms else float("nan")
    print(f"started {started}/{a.flights}, finished {finished}/{a.flights}; median RMS {med:.3f} m "
          f"(no faults {clean.get('rms_error_m', float('nan')):.3f} m)")


if __name__ == "__main__":
    main()
