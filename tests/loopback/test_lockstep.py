"""Lockstep with the bundled simulator (sim/lockstep.py, flight/session.py): the same command gives the same
flight, quiet or beside a busy loop; and a standalone apf-sim in lockstep waits for its controller."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys

import pytest

from apf_gcs.testing.procs import MISSION_DIR, finish, gcs

pytestmark = pytest.mark.integration

FIGURES = ("rms_error_m", "p95_error_m", "max_error_m", "setpoints", "setpoints_sent", "hold_setpoints",
           "exit_code", "end_reason", "flight_stats", "schedule", "limits")


def demo(tmp_path, name: str) -> tuple[dict, bytes, str]:
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "rectangle.yaml"), "--speedup", "max",
                                  "--duration", "60", log_dir=tmp_path / name), timeout_s=240)
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    return {k: summary.get(k) for k in FIGURES}, (tmp_path / name / "rectangle.csv").read_bytes(), err


def test_the_same_command_flies_the_same_flight_quiet_and_beside_a_busy_loop(tmp_path):
    quiet, quiet_csv, _ = demo(tmp_path, "quiet")
    busy = subprocess.Popen([sys.executable, "-c", "while 1: pass"])
    try:
        loaded, loaded_csv, _ = demo(tmp_path, "loaded")
    finally:
        busy.kill()
    assert loaded == quiet  # every figure, every counter
    assert loaded_csv == quiet_csv  # byte for byte
    assert quiet["schedule"]["late_periods"] == 0 and quiet["schedule"]["stalls"] == 0
    sim_stats = (tmp_path / "quiet" / "apf-sim.log").read_text().splitlines()[-1]
    stats = json.loads(sim_stats.split("stats ", 1)[1])
    assert stats["lockstep_exchanges"] > 1000 and stats.get("lockstep_unanswered", 0) == 0


def test_a_simulator_that_stops_handing_over_steps_ends_the_flight_as_a_lost_link(tmp_path):
    import os
    import signal

    from apf_gcs.testing.procs import wait_for_rows

    flight = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "10", log_dir=tmp_path)
    wait_for_rows(tmp_path / "circle.csv", 50, flight)
    with open(f"/proc/{flight.pid}/task/{flight.pid}/children") as f:
        (child,) = [int(p) for p in f.read().split()]
    os.kill(child, signal.SIGSTOP)  # alive, and silent: no step is handed over
    try:
        rc, summary, err = finish(flight, timeout_s=60)
    finally:
        with contextlib.suppress(ProcessLookupError):  # (apf-gcs stops its simulator as it ends)
            os.kill(child, signal.SIGCONT)
    assert rc == 3 and summary["end_reason"] == "link lost", err
    assert "the simulator handed over no step for 10 s" in err  # (wall time: the vehicle's clock stopped with it)
