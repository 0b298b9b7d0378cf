"""``apf-gcs --check``: the readiness verdicts in-process, then the command
against the bundled simulator (the SITL tier checks the real autopilots)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from apf_gcs.mavlink import telemetry as tm
from apf_gcs.flight.check import INFO, NOT_READY, OK, Readiness
from apf_gcs.mavlink.dialect import mavlink
from gcsproc import free_udp_port, tlog_messages
from simproc import READY_AT_ONCE

ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
STANDBY, BOOT = mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_BOOT
STABILIZE = 0
NOW = 100.0


def ready_vehicle(**heartbeat) -> Readiness:
    """A vehicle that has shown everything a flight needs."""
    r = Readiness(1)
    hb = dict(mav_type=mavlink.MAV_TYPE_QUADROTOR, autopilot=ARDUPILOT, custom_mode=STABILIZE, armed=False,
              system_status=STANDBY)
    hb.update(heartbeat)
    for ev in (tm.Heartbeat(**hb), tm.SysStatus(True), tm.EstimatorStatus(True),
               tm.LocalPosition(1000, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), tm.AutopilotVersion((4 << 24) | (7 << 16)),
               tm.ParamValue("GUID_TIMEOUT", 3.0), tm.ParamValue("FS_GCS_ENABLE", 0.0),
               tm.ParamValue("DISARM_DELAY", 10.0)):
        r.handle(ev, 1, NOW)
    return r


def states(r: Readiness, now: float = NOW) -> dict[str, tuple[str, str]]:
    return {row.item: (row.state, row.detail) for row in r.rows(now, rate_hz=20.0)}


def test_that_a_vehicle_that_shows_everything_is_ready():
    r = ready_vehicle()
    assert r.ready(NOW, 20.0) and r.complete(optional_too=True)
    s = states(r)
    assert s["autopilot"] == (OK, "ArduPilot 4.7.0-dev")
    assert s["GUID_TIMEOUT"][0] == OK and s["GUID_TIMEOUT"][1].startswith("3 s")
    assert s["FS_GCS_ENABLE"] == (INFO, "0 (off: losing the ground link triggers nothing)")
    assert s["mode"] == (INFO, "STABILIZE now; the flight uses GUIDED, LOITER and LAND")


@pytest.mark.parametrize("spoil, item, detail", [
    (lambda r: r.handle(tm.Heartbeat(2, ARDUPILOT, 0, False, BOOT), 1, NOW), "system status", "BOOT"),
    (lambda r: r.handle(tm.Heartbeat(2, ARDUPILOT, 0, True, STANDBY), 1, NOW), "disarmed", "armed"),
    (lambda r: (r.handle(tm.SysStatus(False), 1, NOW), r.handle(tm.StatusText(3, "PreArm: Compass not calibrated"),
                                                                1, NOW)),
     "pre-arm checks", "failing (SYS_STATUS): PreArm: Compass not calibrated"),
    (lambda r: r.handle(tm.EstimatorStatus(False), 1, NOW), "estimator", "no absolute position"),
    (lambda r: r.handle(tm.ParamValue("GUID_TIMEOUT", 0.1), 1, NOW), "GUID_TIMEOUT", "0.1 s"),
    (lambda r: r.v.params.pop("GUID_TIMEOUT"), "GUID_TIMEOUT", "no answer"),
    (lambda r: r.handle(tm.Heartbeat(mavlink.MAV_TYPE_FIXED_WING, ARDUPILOT, 0, False, STANDBY), 1, NOW),
     "vehicle", "FIXED_WING: apf-gcs flies multicopters"),
])
def test_that_each_missing_item_is_not_ready_and_says_what(spoil, item, detail):
    r = ready_vehicle()
    spoil(r)
    state, text = states(r)[item]
    assert state == NOT_READY and detail in text, text
    assert not r.ready(NOW, 20.0)


def test_that_a_stale_position_and_another_autopilot_are_not_ready():
    assert states(ready_vehicle(), NOW + 5.0)["position estimate"] == (NOT_READY, "no LOCAL_POSITION_NED")
    other = ready_vehicle(autopilot=mavlink.MAV_AUTOPILOT_GENERIC)
    assert states(other)["autopilot"][0] == NOT_READY and not other.ready(NOW, 20.0)


def test_that_other_components_and_stations_do_not_speak_for_the_autopilot():
    r = ready_vehicle()
    r.handle(tm.Heartbeat(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, True, BOOT), 1, NOW)
    r.handle(tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, ARDUPILOT, 0, True, BOOT), 42, NOW)  # another component
    assert r.ready(NOW, 20.0)


def check(tmp_path, *args, timeout_s=60):
    return subprocess.run([sys.executable, "-m", "apf_gcs", "--check", "--log-dir", str(tmp_path), *args],
                          capture_output=True, text=True, timeout=timeout_s)


def sent_commands(tmp_path) -> set[int]:
    return {m.command for m in tlog_messages(tmp_path / "check.tlog")
            if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == 255}


@pytest.mark.integration
def test_the_bundled_simulator_ready_at_once_checks_ready_and_is_left_alone(tmp_path):
    sim_params = [x for p in READY_AT_ONCE[1::2] for x in ("--sim-param", p)]
    r = check(tmp_path, *sim_params, "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(r.stdout)
    assert report["ready"] and {row["item"] for row in report["rows"]} >= {"pre-arm checks", "GUID_TIMEOUT"}
    assert sent_commands(tmp_path) <= {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE}


@pytest.mark.integration
def test_a_booting_vehicle_checks_not_ready_with_exit_4_and_no_vehicle_exit_3(tmp_path):
    r = check(tmp_path / "booting")  # the bundled sim's ArduCopter timings: pre-arm after 23.5 s
    assert r.returncode == 4, r.stdout + r.stderr
    assert "pre-arm checks     NOT READY" in r.stdout and r.stdout.strip().endswith("or stop")
    r = check(tmp_path / "none", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--heartbeat-timeout", "1")
    assert r.returncode == 3 and r.stderr.strip().splitlines() == [
        "apf-gcs: error: timed out after 1 s waiting for the HEARTBEAT of system 1"]
