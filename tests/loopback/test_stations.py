"""``--out URL``: a second ground station (pymavlink here, QGroundControl or
MAVProxy in use) watches a flight and can take it over, through apf-gcs and
through apf-sim."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from apf_gcs.testing.procs import MISSION_DIR, finish, gcs, tlog_messages
from apf_gcs.testing.simclient import running_sim

from apf_gcs.mavlink.dialect import connect, mavutil  # noqa: E402

mavlink = mavutil.mavlink
STATION_SYSID = 254
LOITER = 5


def station():
    """A ground station listening on a free loopback port, as QGroundControl listens on 14550."""
    conn = connect("udpin:127.0.0.1:0", source_system=STATION_SYSID, source_component=190)
    return conn, conn.port.getsockname()[1]


def until(conn, kind, cond, timeout_s: float, alive=lambda: True):
    """The first message of ``kind`` meeting ``cond``, read as it comes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert alive(), "the process ended first"
        m = conn.recv_match(type=kind, blocking=True, timeout=0.1)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"no {kind} as wanted within {timeout_s} s")


@pytest.mark.integration
def test_that_a_station_on_out_watches_the_flight_and_can_take_it_over(tmp_path):
    conn, port = station()
    try:
        flight = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "20",
                     "--out", f"udpout:127.0.0.1:{port}", log_dir=tmp_path)
        alive = lambda: flight.poll() is None  # noqa: E731
        # it watches: the vehicle's own heartbeat in GUIDED, armed, then the vehicle in the air
        until(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == 4
              and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 60, alive)
        until(conn, "LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == 1 and -m.z > 0.8, 60, alive)
        # it takes over: its mode change reaches the (signed) bundled sim, and its answer comes back
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                   mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER, 0, 0, 0, 0, 0)
        ack = until(conn, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE
                    and m.target_system == STATION_SYSID, 30, alive)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        rc, summary, err = finish(flight, timeout_s=60)
    finally:
        conn.close()
    assert rc == 5, err  # a takeover
    assert "left GUIDED for LOITER" in err
    stats = summary["station_stats"]
    assert stats["urls"] == [f"udpout:127.0.0.1:{port}"]
    assert stats["from_stations"] >= 2 and stats["to_stations"] > 100
    assert summary["link_stats"]["station_frames_to_vehicle"] >= 2
    # the station's command is in the flight's .tlog, with the station's own system id
    commands = [m for m in tlog_messages(tmp_path / "flight.tlog") if m.get_type() == "COMMAND_LONG"
                and m.get_srcSystem() == STATION_SYSID]
    assert [m.command for m in commands] == [mavlink.MAV_CMD_DO_SET_MODE]


def test_that_apf_sim_copies_what_it_sends_to_a_station_and_obeys_it():
    conn, port = station()
    try:
        with running_sim("--out", f"udpout:127.0.0.1:{port}") as sim:
            until(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1, 10)
            conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            answers: dict = {}
            until(conn, ["AUTOPILOT_VERSION", "COMMAND_ACK"], lambda m: m.get_srcSystem() == 1 and (
                m.get_type() != "COMMAND_ACK" or m.target_system == STATION_SYSID)
                and answers.setdefault(m.get_type(), m) is not None and len(answers) == 2, 10)
            assert answers["COMMAND_ACK"].result == mavlink.MAV_RESULT_ACCEPTED
            # the main link sees the station's answer too: a copy, not a second vehicle
            sim.recv("AUTOPILOT_VERSION", 10)
            sim.stop()
            assert sim.stats["stations_from_stations"] >= 1 and sim.stats["stations_to_stations"] > 10
    finally:
        conn.close()


@pytest.mark.parametrize("url, message", [
    ("foo:bar", "foo:bar"),
    ("/dev/ttyUSB0,57600", "a station is reached over UDP or TCP"),
    ("tcp:127.0.0.1:1", "--out tcp:127.0.0.1:1: cannot open"),
])
def test_that_a_bad_station_is_one_line_and_exit_2(tmp_path, url, message):
    for cmd in (["-m", "apf_gcs", "--mission", "circle", "--log-dir", str(tmp_path)], ["-m", "apf_sim"]):
        r = subprocess.run([sys.executable, *cmd, "--out", url], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (cmd, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "--out" in lines[0] and message in lines[0], (cmd, r.stderr)


@pytest.mark.integration
def test_that_px4s_estimator_reset_in_its_odometry_brakes_the_flight_once_over_mavlink(tmp_path):
    # apf-sim as PX4 sends ODOMETRY with its estimator's reset counter (SIM_EKF_RESETS), as EKF2 does; a station
    # steps it mid-track, as a reset of PX4's estimate would: the flight brakes once, says so, and flies on
    from apf_gcs.testing.procs import free_udp_port, sim, stop, wait_for_rows

    conn, station_port = station()
    port = free_udp_port()
    vehicle = sim("--autopilot", "px4", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", "6", "--lockstep",
                  "--out", f"udpout:127.0.0.1:{station_port}")
    try:
        flight = gcs("--connect", f"udpin:127.0.0.1:{port}", "--lockstep", "--set-failsafe-params", "--mission",
                     str(MISSION_DIR / "circle.yaml"), "--alt-offset", "2.5", "--duration", "50", "--end", "land",
                     log_dir=tmp_path)
        wait_for_rows(tmp_path / "circle.csv", 200, flight)  # 10 s into the track, 7 s of wall before its end
        until(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1, 10)  # (the station hears where apf-sim is)
        conn.mav.param_set_send(1, 1, b"SIM_EKF_RESETS", 1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        rc, summary, err = finish(flight, timeout_s=120)
    finally:
        conn.close()
        stop(vehicle)
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert summary["flight_stats"]["estimator_resets"] == 1, summary["flight_stats"]
    assert summary["flight_stats"]["estimate_jump_brakes"] == 1, summary["flight_stats"]
    assert "warning: the autopilot reset its estimate (ODOMETRY reset_counter now 1): braking for 2 s" in err
