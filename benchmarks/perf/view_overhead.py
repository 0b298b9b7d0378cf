"""What recording a flight costs the control loop: the same flight with the recording (flight.rrd and
flight.mcap), with ``--view web`` as well, with a browser connected to it, and with neither (``--no-record``),
in one run of this script; then a formation of three the same ways.

Each single flight is the circle at ``--rate 50`` against a standalone apf-sim in real time (``--connect``:
paced by the wall, as a real vehicle is, so that the latency means something), ``--duration`` s of tracking.
Per flight: the setpoints sent, the control loop's latency p99 (a position in, its setpoint out), apf-gcs's own
CPU (its process's user + system seconds over the flight's wall seconds, sampled with psutil), and its peak
resident memory. "a browser connected": headless Chromium (Playwright, the system's browser, as the browser
test drives it) shows the served viewer for the whole flight.

The formation (``figure_eight_three``, its bundled apf-sims in lockstep at ``--speedup max``, ``--duration`` s)
has no wall-paced latency to measure: there the cost shows as apf-gcs's wall and CPU seconds for the same
flight, and the same slot RMS.

    python benchmarks/perf/view_overhead.py [--duration 60] [--repeats 1] [--no-formation]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import psutil

CASES = {"no recording": ("--no-record",), "recording": (), "recording and --view web": ("--view", "web"),
         "recording and --view web, a browser connected": ("--view", "web", "BROWSER")}
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def browse(url: str, stop: threading.Event, shown: list) -> None:
    """Headless Chromium on the viewer at ``url`` until ``stop``; ``shown`` gets True once its canvas is up."""
    import shutil

    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=shutil.which("chromium") or "/usr/bin/chromium", headless=True,
                                     args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(url, timeout=60_000)
        page.wait_for_selector("canvas", timeout=60_000)
        shown.append(True)
        while not stop.is_set():
            page.wait_for_timeout(500)
        browser.close()


def fly(extra: tuple[str, ...], duration: float) -> dict:
    from apf_gcs.testing.procs import free_udp_port

    browser = "BROWSER" in extra
    extra = tuple(a for a in extra if a != "BROWSER")

    with tempfile.TemporaryDirectory(prefix="apf-view-") as tmp:
        port = free_udp_port()
        sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                                "--speedup", "1", "--param", "SIM_EKF_S=1"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        cmd = [sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}", "--mission", "circle",
               "--rate", "50", "--duration", str(duration), "--set-failsafe-params", "--log-dir", tmp, "--quiet",
               "--json", *extra]
        try:
            t0 = time.monotonic()
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE if browser else subprocess.DEVNULL, text=True)
            stop, shown = threading.Event(), []
            if browser:
                said = []
                for line in proc.stderr:
                    said.append(line)
                    if (m := re.search(r"the live view: (http://\S+)", line)) is not None:
                        url = m[1]
                        break
                else:
                    raise SystemExit(f"apf-gcs said no live view URL: {''.join(said[-5:])}")
                threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()  # drained
                viewer = threading.Thread(target=browse, args=(url, stop, shown), daemon=True)
                viewer.start()
            ps = psutil.Process(proc.pid)
            cpu, rss = 0.0, 0
            while proc.poll() is None:
                try:
                    t = ps.cpu_times()
                    cpu, rss = t.user + t.system, max(rss, ps.memory_info().rss)
                except psutil.Error:
                    break
                time.sleep(0.2)
            out = proc.stdout.read() if proc.stdout is not None else ""
            proc.wait()
            wall = time.monotonic() - t0
            stop.set()
            if browser and not shown:
                raise SystemExit("the browser never showed the viewer")
        finally:  # (the simulator never outlives the measurement)
            sim.terminate()
            sim.wait(10)
        s = json.loads(out.strip().splitlines()[-1])
    return {"rc": proc.returncode, "sent": s.get("setpoints_sent"), "cpu_pct": 100.0 * cpu / wall,
            "rss_mb": rss / 2**20, "p99_ms": s.get("latency_ms_p99"), "rms": s.get("rms_error_m"),
            "dropped": (s.get("recording") or {}).get("dropped")}


FORMATION_CASES = {"no recording": ("--no-record",), "recording": (), "recording and --view web": ("--view", "web")}


def fly_formation(extra: tuple[str, ...], duration: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="apf-view-formation-") as tmp:
        cmd = [sys.executable, "-m", "apf_gcs", "formation", "figure_eight_three", "--speedup", "max", "--duration",
               str(duration), "--log-dir", tmp, "--json", *extra]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        ps = psutil.Process(proc.pid)
        cpu = 0.0
        while proc.poll() is None:
            try:
                t = ps.cpu_times()
                cpu = t.user + t.system
            except psutil.Error:
                break
            time.sleep(0.1)
        out = proc.stdout.read() if proc.stdout is not None else ""
        wall = time.monotonic() - t0
        s = json.loads(out.strip().splitlines()[-1])
    return {"rc": proc.returncode, "wall_s": wall, "cpu_s": cpu, "rms": s.get("slot_rms_m"),
            "dropped": (s.get("recording") or {}).get("dropped")}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--no-formation", action="store_true", help="the single flights only")
    p.add_argument("--cases", nargs="*", help="only the single flights whose names contain one of these words")
    a = p.parse_args()
    print("| case | exit | setpoints sent | latency p99 (ms) | apf-gcs CPU, % of a core (median) | peak RSS (MB) | "
          "frames dropped | RMS |")
    print("|---|---|---|---|---|---|---|---|")
    for name, extra in CASES.items():
        if a.cases and not any(w in name for w in a.cases):
            continue
        runs = [fly(extra, a.duration) for _ in range(a.repeats)]
        r = runs[0]
        print(f"| {name} | {r['rc']} | {r['sent']} | {r['p99_ms']:.2f} | "
              f"{statistics.median(x['cpu_pct'] for x in runs):.1f} | {max(x['rss_mb'] for x in runs):.0f} | "
              f"{r['dropped']} | {r['rms']:.3f} |", flush=True)
    if a.no_formation:
        return 0
    print("\n| a formation of three, lockstep at --speedup max | exit | wall s (median) | apf-gcs CPU s (median) | "
          "frames dropped | slot RMS (m) |")
    print("|---|---|---|---|---|---|")
    for name, extra in FORMATION_CASES.items():
        runs = [fly_formation(extra, a.duration) for _ in range(a.repeats)]
        r = runs[0]
        rms = ", ".join(f"{x:.3f}" for x in r["rms"] or [])
        print(f"| {name} | {r['rc']} | {statistics.median(x['wall_s'] for x in runs):.1f} | "
              f"{statistics.median(x['cpu_s'] for x in runs):.1f} | {r['dropped']} | {rms} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
