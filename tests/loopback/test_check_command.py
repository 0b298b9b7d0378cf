"""``apf-gcs --check`` as a command, against the bundled simulator (the SITL tier
checks the real autopilots): what it prints, its exit codes, and that it never
arms or changes anything."""

from __future__ import annotations

import json
import re
import subprocess
import sys

from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.procs import free_udp_port, tlog_messages
from apf_gcs.testing.simclient import READY_AT_ONCE


def check(tmp_path, *args, timeout_s=60):
    return subprocess.run([sys.executable, "-m", "apf_gcs", "--check", "--log-dir", str(tmp_path), *args],
                          capture_output=True, text=True, timeout=timeout_s)


def sent_commands(tmp_path) -> set[int]:
    return {m.command for m in tlog_messages(tmp_path / "check.tlog")
            if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == 255}


def test_the_bundled_simulator_ready_at_once_checks_ready_and_is_left_alone(tmp_path):
    sim_params = [x for p in READY_AT_ONCE[1::2] for x in ("--sim-param", p)]
    r = check(tmp_path, *sim_params, "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert report["ready"] and {row["item"] for row in report["rows"]} >= {"pre-arm checks", "GUID_TIMEOUT"}
    assert sent_commands(tmp_path) <= {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE}


def test_a_booting_vehicle_checks_not_ready_with_exit_4_and_no_vehicle_exit_3(tmp_path):
    r = check(tmp_path / "booting")  # the bundled sim's ArduCopter timings: pre-arm after 23.5 s
    assert r.returncode == 4, r.stdout + r.stderr
    assert re.search(r"^  pre-arm checks +NOT READY ", r.stdout, re.M) and r.stdout.strip().endswith("or stop")
    r = check(tmp_path / "none", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout", "1")
    assert r.returncode == 3 and r.stderr.strip().splitlines() == [
        "apf-gcs: error: timed out after 1 s waiting for the HEARTBEAT of system 1"]
