"""Run apf-gcs (and apf-sim) as processes for the loopback integration tests."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# The bundled apf-sim has its EKF position 41.5 s after boot, as ArduCopter SITL does: 4 s of wall time
# at speed-up 10 in every loopback flight. These flights are about what follows, so theirs comes 2 s
# after boot. The wait itself is tested in process (tests/test_flight.py), by --check (tests/test_check.py)
# and against apf-sim's own timings (tests/test_sim_autopilots.py).
QUICK_EKF = "SIM_EKF_S=2"  # apf-gcs --sim-param, apf-sim --param


def gcs(*args: str, log_dir: Path, timeout_s: float = 120.0, **popen) -> subprocess.Popen:
    """apf-gcs with these arguments; the bundled simulator (no --connect) with QUICK_EKF unless an
    argument sets SIM_EKF_S itself."""
    quick = () if "--connect" in args or any(a.startswith("SIM_EKF_S=") for a in args) else ("--sim-param", QUICK_EKF)
    return subprocess.Popen([sys.executable, "-m", "apf_gcs", *args, *quick, "--log-dir", str(log_dir), "--quiet",
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def finish(proc: subprocess.Popen, timeout_s: float = 120.0) -> tuple[int, dict, str]:
    out, err = proc.communicate(timeout=timeout_s)
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    return proc.returncode, summary, err


def sim(*args: str) -> subprocess.Popen:
    """A standalone apf-sim, its EKF as QUICK_EKF's unless an argument sets SIM_EKF_S."""
    quick = () if any(a.startswith("SIM_EKF_S=") for a in args) else ("--param", QUICK_EKF)
    return subprocess.Popen([sys.executable, "-m", "apf_sim", *args, *quick], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.terminate()
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err or ""


def wait_for_rows(csv_path: Path, n: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Until a flight's CSV has n rows: the readiness signal that tracking is under way."""
    import time

    deadline = time.monotonic() + timeout_s
    while not csv_path.exists() or csv_path.read_text().count("\n") < n + 1:
        assert time.monotonic() < deadline and proc.poll() is None, "the flight did not start tracking"
        time.sleep(0.05)


def sim_stats(text: str) -> dict:
    for line in text.splitlines():
        if line.startswith("apf-sim: stats "):
            return json.loads(line[len("apf-sim: stats "):])
    raise AssertionError(f"no stats line in: {text!r}")


def tlog_messages(path: Path) -> list:
    """Every message of a .tlog, read back with pymavlink's own log reader."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    return msgs


def fault_proxy(listen_port: int, forward_port: int, *faults: str) -> subprocess.Popen:
    """apf_sim.faultproxy between a client on ``listen_port`` and a server on ``forward_port``,
    returned once it says it is ready."""
    proc = subprocess.Popen([sys.executable, "-m", "apf_sim.faultproxy", "--listen", f"127.0.0.1:{listen_port}",
                             "--forward", f"127.0.0.1:{forward_port}", *faults], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # blocks until the ready line, or EOF if it failed to start
    assert line.startswith("faultproxy: ready"), (line, proc.stderr.read() if proc.poll() is not None else "")
    return proc


def proxy_stats(stderr: str) -> dict:
    line = next(ln for ln in stderr.splitlines() if ln.startswith("apf-faultproxy: stats "))
    return json.loads(line[len("apf-faultproxy: stats "):])


# CI flies 70 s of a mission (20 s still, then the rectangle's first six corners and 10 s after the
# altitude step at 60 s); APF_LONG=1 the whole 200 s. Whole missions, one run each, are the benchmarks'
# (benchmarks/sitl_vs_offline.py ...)
TRACK_S = 200.0 if os.environ.get("APF_LONG") else 70.0


def offline_metrics(mission: Path, until_s: float, **simulate_kw):
    """The offline loop's metrics over the same window as a flight of ``until_s`` of tracking."""
    from apf_gcs.core.metrics import metrics
    from apf_gcs.core.mission import load_mission
    from apf_gcs.tools.offline import simulate

    traj = load_mission(mission)
    log = simulate(traj, **simulate_kw).log
    return metrics(log[log[:, 0] <= until_s + 1e-9], traj.start_delay_s)
