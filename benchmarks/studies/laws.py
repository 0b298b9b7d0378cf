"""The paper's law against the preview law: the goals on the AR Drone model, and
a robustness table offline and live against apf-sim.

    python benchmarks/laws.py [--seeds 3] [--skip-live] [--speedup 10]

1. **Goals** (offline, AR Drone model, attitude output, the paper's four
   missions): the preview law's RMS at most half the paper's, its maximum
   horizontal error at most 0.7 of the paper's, and the rectangle's corner
   peaks at most 0.35 m.
2. **Robustness, offline** (every mission, the mean over ``--seeds`` seeds):
   a steady wind of 2 m/s from the north-east with gusts (std 0.5 m/s, 2 s
   Gauss-Markov); target position noise of std 0.02 m per axis (the target
   is then a measured feed: its velocity estimated, and the preview law looks
   nowhere ahead); 20 % of the control periods without telemetry (the last
   command held).
3. **Robustness, live** (the rectangle, apf-gcs against the bundled apf-sim
   AR Drone in attitude output): the same wind (``--sim-param``), the
   rectangle as a noisy LPS feed (``examples/lps_sender.py --mission
   --noise 0.02``; the error is measured against the samples the flight
   sees, noise included), and 20 % datagram loss each way through
   ``apf-faultproxy`` (at half the speed-up).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import MISSION_DIR, MISSION_NAMES, free_udp_port  # noqa: E402

from apf_gcs.core.mission import load_mission  # noqa: E402
from apf_gcs.tools.offline import Disturbances, simulate  # noqa: E402

LAWS = ("paper", "preview")
WIND = Disturbances(wind_m_s=2.0, wind_from_deg=45.0, gust_m_s=0.5)
SCENARIOS = {
    "nominal": Disturbances(),
    "wind 2 m/s + gusts 0.5 m/s": WIND,
    "target noise 0.02 m (a feed)": Disturbances(target_noise_m=0.02),
    "telemetry loss 20 %": Disturbances(telemetry_loss=0.2),
}
WIND_FLAGS = ("--sim-param", "SIM_WIND_SPD=2", "--sim-param", "SIM_WIND_DIR=45", "--sim-param", "SIM_WIND_GUST=0.5")


def offline(mission: str, law: str, d: Disturbances, seeds: int) -> tuple[float, float]:
    """Mean RMS and mean maximum horizontal error over the seeds (one run if nothing is random)."""
    traj = load_mission(MISSION_DIR / f"{mission}.yaml")
    random = d.target_noise_m > 0 or d.gust_m_s > 0 or d.telemetry_loss > 0
    runs = [simulate(traj, law=law, disturbances=replace(d, seed=s)).metrics for s in range(seeds if random else 1)]
    return float(np.mean([m.rms_error_m for m in runs])), float(np.mean([m.max_horizontal_error_m for m in runs]))


def goals() -> None:
    print("| mission | paper RMS [m] | preview RMS [m] | ratio (goal <= 0.5) | paper max horiz. [m] "
          "| preview max horiz. [m] | ratio (goal <= 0.7) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for mission in MISSION_NAMES:
        (pr, pm), (vr, vm) = (offline(mission, law, Disturbances(), 1) for law in LAWS)
        print(f"| {mission} | {pr:.3f} | {vr:.3f} | {vr / pr:.2f} | {pm:.3f} | {vm:.3f} | {vm / pm:.2f} |",
              flush=True)


def robustness_offline(seeds: int) -> None:
    print("\n| scenario | mission | paper RMS [m] | preview RMS [m] | paper max horiz. [m] | preview max horiz. [m] |")
    print("|---|---|---:|---:|---:|---:|")
    for name, d in SCENARIOS.items():
        for mission in MISSION_NAMES:
            (pr, pm), (vr, vm) = (offline(mission, law, d, seeds) for law in LAWS)
            print(f"| {name} | {mission} | {pr:.3f} | {vr:.3f} | {pm:.3f} | {vm:.3f} |", flush=True)


def _gcs(args: list[str], timeout_s: float = 900) -> dict | str:
    with tempfile.TemporaryDirectory() as logs:
        r = subprocess.run([sys.executable, "-m", "apf_gcs", *args, "--log-dir", logs, "--quiet", "--json"],
                           capture_output=True, text=True, timeout=timeout_s)
    if r.returncode != 0:
        return f"exit {r.returncode}: {r.stderr.strip().splitlines()[-1][:70] if r.stderr.strip() else ''}"
    return json.loads(r.stdout.strip().splitlines()[-1])


def live(law: str, scenario: str, speedup: int) -> dict | str:
    mission = str(MISSION_DIR / "rectangle.yaml")
    base = ["--mission", mission, "--output", "attitude", "--law", law]
    if scenario == "nominal":
        return _gcs([*base, "--speedup", str(speedup)])
    if scenario.startswith("wind"):
        return _gcs([*base, "--speedup", str(speedup), *WIND_FLAGS])
    if scenario.startswith("target noise"):
        port = free_udp_port()
        sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(port),
                                   "--mission", mission, "--noise", "0.02", "--speedup", str(speedup),
                                   "--duration", "400"])
        try:
            return _gcs([*base, "--target", f"lps:127.0.0.1:{port}", "--speedup", str(speedup), "--duration", "200",
                         "--metrics-from", "20"])
        finally:
            sender.kill()
            sender.wait()
    slow = max(1, speedup // 2)  # telemetry loss: a standalone apf-sim behind the fault proxy
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    sim = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpin:127.0.0.1:{sim_port}",
                            "--speedup", str(slow)],  # it starts where the rectangle's drone does, at 0, 0, 0
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    proxy = subprocess.Popen([sys.executable, "-m", "apf_sim.faultproxy", "--listen", f"127.0.0.1:{proxy_port}",
                              "--forward", f"127.0.0.1:{sim_port}", "--loss", "0.2", "--seed", "1"],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proxy.stdout is not None and proxy.stdout.readline().startswith("faultproxy: ready")
        return _gcs([*base, "--connect", f"udpout:127.0.0.1:{proxy_port}", "--set-failsafe-params",
                     "--airframe", "ardrone",
                     "--speedup", str(slow)])
    finally:
        for p in (proxy, sim):
            p.kill()
            p.wait()


def robustness_live(speedup: int) -> None:
    print("\n| scenario (live, rectangle) | paper RMS [m] | preview RMS [m] | paper max horiz. [m] "
          "| preview max horiz. [m] |")
    print("|---|---:|---:|---:|---:|")
    for name in SCENARIOS:
        r = {law: live(law, name, speedup) for law in LAWS}
        cells = [f"{r[law]['rms_error_m']:.3f}" if isinstance(r[law], dict) else str(r[law]) for law in LAWS]
        maxes = [f"{r[law]['max_horizontal_error_m']:.3f}" if isinstance(r[law], dict) else "" for law in LAWS]
        print(f"| {name} | {cells[0]} | {cells[1]} | {maxes[0]} | {maxes[1]} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--skip-live", action="store_true")
    a = ap.parse_args()
    goals()
    robustness_offline(a.seeds)
    if not a.skip_live:
        robustness_live(a.speedup)


if __name__ == "__main__":
    main()
