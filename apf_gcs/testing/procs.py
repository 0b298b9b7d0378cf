"""apf-gcs and apf-sim as processes, for the loopback tests and the benchmarks: a
flight started and finished, a standalone simulator, the fault proxy, a
flight's logs read back, a free loopback port, a process's CPU time, and a
whole flight on a cold-booted SITL."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from apf_gcs.core.mission import packaged_missions
from apf_gcs.mavlink.dialect import connect

from .sitl import slipped

ROOT = Path(__file__).resolve().parents[2]  # the repository, for its examples (in an editable install)
MISSION_DIR = packaged_missions()["rectangle"].parent  # the packaged missions (from a wheel too)
MISSION_NAMES = ("rectangle", "triangle", "circle", "figure_eight")
SITL_ALT_OFFSET_M = {"ardupilot": 0.0, "px4": 2.5}  # PX4's height estimate wanders (its README)


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def cpu_s(pid: int) -> float | None:
    """utime + stime of a process, in seconds (from /proc), or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# The bundled apf-sim has its EKF position 41.5 s after boot, as ArduCopter SITL does: 4 s of wall time
# at speed-up 10 in every loopback flight. These flights are about what follows, so theirs comes 2 s
# after boot. The wait itself is tested in process (tests/test_flight.py), by --check (tests/test_check.py)
# and against apf-sim's own timings (tests/test_sim_autopilots.py).
QUICK_EKF = "SIM_EKF_S=2"  # apf-gcs --sim-param, apf-sim --param


def gcs(*args: str, log_dir: Path, timeout_s: float = 120.0, record: bool = False, **popen) -> subprocess.Popen:
    """apf-gcs with these arguments; the bundled simulator (no --connect) with QUICK_EKF unless an
    argument sets SIM_EKF_S itself. Without ``record`` (or ``--view``), ``--no-record``: the suite's flights
    measure the control loop as it was, and the recording has its own tests (tests/*/test_recording.py,
    test_view.py) and benchmark (benchmarks/perf/view_overhead.py)."""
    quick = () if "--connect" in args or any(a.startswith("SIM_EKF_S=") for a in args) else ("--sim-param", QUICK_EKF)
    quiet_view = () if record or "--view" in args else ("--no-record",)
    return subprocess.Popen([sys.executable, "-m", "apf_gcs", *args, *quick, *quiet_view, "--log-dir", str(log_dir),
                             "--quiet", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def finish(proc: subprocess.Popen, timeout_s: float = 120.0) -> tuple[int, dict, str]:
    out, err = proc.communicate(timeout=timeout_s)
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    return proc.returncode, summary, err


def soundly(fly, speedup: int, flights: int = 3, judge=slipped):
    """``fly(speedup)``, a wall-paced flight's (exit code, summary, stderr); again at half the speed-up, saying so,
    while apf-gcs says its own schedule slipped (exit 14: a loaded machine's slow answers, no measurement; with
    ``judge=sitl.said_slipped``, whatever else ended the flight), ``flights`` in all at most, as ``sitl.flown``
    does for a SITL's."""
    out = fly(speedup)
    for _ in range(flights - 1):
        if not judge(out) or speedup <= 1:
            break
        s = out[1]
        why = s.get("error") if out[0] == 14 else ((s.get("schedule") or {}).get("slipped")
                                                   or f"vehicle {s.get('schedule_slipped')}'s schedule slipped")
        print(f"at speed-up {speedup} the machine was too busy ({why}): flying again at {speedup // 2}")
        speedup //= 2
        out = fly(speedup)
    return out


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
    deadline = time.monotonic() + timeout_s
    while not csv_path.exists() or csv_path.read_text().count("\n") < n + 1:
        if proc.poll() is not None:
            err = proc.stderr.read() if proc.stderr is not None else ""
            raise AssertionError(f"the flight ended (exit {proc.returncode}) before {n} rows: {err.strip()[-800:]}")
        assert time.monotonic() < deadline, f"the flight did not track {n} rows within {timeout_s} s"
        time.sleep(0.05)


def sim_stats(text: str) -> dict:
    for line in text.splitlines():
        if line.startswith("apf-sim: stats "):
            return json.loads(line[len("apf-sim: stats "):])
    raise AssertionError(f"no stats line in: {text!r}")


def tlog_messages(path: Path) -> list:
    """Every message of a .tlog, read back with pymavlink's own log reader."""
    log = connect(str(path))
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
    assert proc.stdout is not None and proc.stderr is not None
    line = proc.stdout.readline()  # blocks until the ready line, or EOF if it failed to start
    assert line.startswith("faultproxy: ready"), (line, proc.stderr.read() if proc.poll() is not None else "")
    return proc


def proxy_stats(stderr: str) -> dict:
    line = next(ln for ln in stderr.splitlines() if ln.startswith("apf-faultproxy: stats "))
    return json.loads(line[len("apf-faultproxy: stats "):])


# APF_LONG=1: the long versions of the tests marked slow, every mission and configuration of the parametrized
# flights, and the whole of each mission (CI runs the short ones: the suite's time, docs/development.md)
LONG = bool(os.environ.get("APF_LONG"))
# CI flies 70 s of a mission (20 s still, then the rectangle's first six corners and 10 s after the
# altitude step at 60 s); APF_LONG=1 the whole 200 s. Whole missions, one run each, are the benchmarks'
# (benchmarks/sitl_vs_offline.py ...)
TRACK_S = 200.0 if LONG else 70.0
# and on each autopilot two missions, one with corners (ending in a landing) and one without (ending in a
# hold); APF_LONG=1 all four (every mission on both: benchmarks/studies/defaults.py)
SITL_MISSIONS = MISSION_NAMES if LONG else ("rectangle", "figure_eight")


def offline_metrics(mission: Path, until_s: float, **simulate_kw):
    """The offline loop's metrics over the same window as a flight of ``until_s`` of tracking."""
    from apf_gcs.core.metrics import metrics
    from apf_gcs.core.mission import load_mission
    from apf_gcs.tools.offline import simulate  # the testing layer may use the tools

    traj = load_mission(mission)
    log = simulate(traj, **simulate_kw).log
    return metrics(log[log[:, 0] <= until_s + 1e-9], traj.start_delay_s)


def sitl_missing(kind: str) -> str | None:
    """Why that SITL cannot be flown here (apf_gcs.testing.sitl says where it looks), or None."""
    from apf_gcs.testing.sitl import ardupilot_binary, px4_start, why_missing

    return None if (ardupilot_binary() if kind == "ardupilot" else px4_start()) is not None else why_missing(kind)


def fly_sitl(kind: str, mission: Path, speedup: int, flags: tuple[str, ...],
             instance: int = 5, log_dir: Path | None = None, any_exit: bool = False) -> tuple[dict | None, str, float]:
    """One whole flight of ``mission`` on a cold-booted SITL (apf_gcs.testing.sitl finds it), PX4's
    lifted by SITL_ALT_OFFSET_M: (summary, or None if it did not exit 0, stderr, wall seconds); with
    ``any_exit`` the summary of any flight that wrote one. The logs are kept in ``log_dir`` if given."""
    from apf_gcs.testing.sitl import start

    alt_offset_m = SITL_ALT_OFFSET_M[kind]

    with start(kind, speedup, instance=instance) as sitl, tempfile.TemporaryDirectory() as tmp:
        logs = str(log_dir) if log_dir is not None else tmp
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", sitl.connect, *sitl.failsafe_flags,
                            "--sysid", str(sitl.sysid),
                            "--mission", str(mission), "--speedup", str(speedup), "--alt-offset", str(alt_offset_m),
                            *flags, "--log-dir", logs, "--quiet", "--json", "--no-record"], capture_output=True,
                           text=True,
                           timeout=600)
        wall = time.monotonic() - t0
    if r.returncode != 0 and not (any_exit and r.stdout.strip()):
        return None, f"exit {r.returncode}: {r.stderr.strip()[:80]}", wall
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr, wall
