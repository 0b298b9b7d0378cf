"""Flying without GPS against apf-sim (``SIM_GPS_ENABLE 0``): its estimator has a
position only from what apf-gcs forwards (``--vehicle-pose``), dead-reckoned
between samples, so a sample in the wrong frame flies the vehicle wrong. The
pose feed is the motion-capture stand-in of the SITL tests, fed by apf-sim's own
truth (SIM_STATE, as ArduPilot SITL's), through a second client."""

import csv
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from apf_gcs.testing.mocap import MocapStandin
from apf_gcs.testing.procs import MISSION_DIR, finish, free_udp_port, gcs, sim, soundly, stop
from apf_gcs.testing.sitl import Observer

pytestmark = pytest.mark.integration
SPEEDUP = 4


def fly(tmp_path, *gcs_flags, autopilot="ardupilot", stop_after_rows=None, sim_params=()):
    port, pose_port = free_udp_port(), free_udp_port()
    extra = [a for p in sim_params for a in ("--param", p)]
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{port}", "--speedup", str(SPEEDUP), "--autopilot", autopilot,
                  "--param", "SIM_GPS_ENABLE=0", "--param", "SIM_PREARM_S=1", "--param", "SIM_BOOT_S=0.5", *extra)
    obs = Observer(f"udpout:127.0.0.1:{port}")
    mocap = None
    try:
        obs.wait(lambda o: "HEARTBEAT" in o.last, 10, "apf-sim's heartbeat")
        mocap = MocapStandin(obs, "ardupilot", pose_port, SPEEDUP)  # SIM_STATE in either flavour
        flight = gcs("--connect", f"udpout:127.0.0.1:{port}", "--set-failsafe-params",
                     "--mission", str(MISSION_DIR / "circle.yaml"),
                     "--speedup", str(SPEEDUP), "--vehicle-pose", f"lps:127.0.0.1:{pose_port}", *gcs_flags,
                     log_dir=tmp_path)
        apart, stopped = [], False
        deadline = time.monotonic() + 200
        while flight.poll() is None:
            assert time.monotonic() < deadline, "the flight did not end"
            lp = obs.last.get("LOCAL_POSITION_NED")
            if lp is not None and not stopped:
                e, n, _ = mocap.truth_enu()
                apart.append(math.hypot(lp.y - e, lp.x - n))
            csv = tmp_path / "circle.csv"
            if stop_after_rows and not stopped and csv.exists() and csv.read_text().count("\n") > stop_after_rows:
                mocap.stop()
                stopped = True
            time.sleep(0.05)
        rc, summary, err = finish(flight)
        if stopped:
            obs.wait(lambda o: not o.armed, 60, "apf-sim disarmed after its pose stopped")
        return rc, summary, err, apart, obs.modes
    finally:
        if mocap is not None:
            mocap.close()
        obs.close()
        stop(vehicle)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_apf_sim_without_gps_flies_on_the_forwarded_pose(tmp_path, autopilot):
    rc, summary, err, apart, _ = fly(tmp_path, "--duration", "40", "--metrics-from", "10", autopilot=autopilot)
    assert rc == 0, err
    assert summary["end_reason"] == "mission complete" and summary["flight_stats"]["pose_sent"] > 100
    assert summary["rms_error_m"] < 0.3, summary["rms_error_m"]
    # its estimate is the forwarded truth, a sample late: the median says so (a sample in the wrong frame would be
    # metres off). The tail is the forwarding's own delay, which a loaded machine stretches (the estimate is
    # carried forward from when a sample arrives), so it is only held to a loose bound
    assert apart, "the observer saw no LOCAL_POSITION_NED"
    assert np.median(apart) < 0.05 and np.percentile(apart, 95) < 1.0, (np.median(apart), max(apart))


def test_apf_sim_refuses_to_arm_without_the_pose_and_apf_gcs_says_what_it_waits_for(tmp_path):
    port = free_udp_port()
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{port}", "--speedup", str(SPEEDUP), "--param", "SIM_GPS_ENABLE=0",
                  "--param", "SIM_PREARM_S=1", "--param", "SIM_BOOT_S=0.5")
    try:
        # a pose feed that nobody sends to: no position estimate, and apf-gcs names both
        rc, summary, err = finish(gcs("--connect", f"udpout:127.0.0.1:{port}", "--set-failsafe-params", "--mission",
                                      str(MISSION_DIR / "circle.yaml"), "--speedup", str(SPEEDUP), "--vehicle-pose",
                                      f"lps:127.0.0.1:{free_udp_port()}", "--ready-timeout", "20", log_dir=tmp_path))
    finally:
        stop(vehicle)
    assert rc == 4, err
    assert "the vehicle's pose from --vehicle-pose" in err and "a position estimate" in err, err
    assert summary["final_armed"] is False


def test_a_pose_that_stops_in_flight_lands_the_vehicle_before_the_autopilots_own_failsafe(tmp_path):
    # apf-gcs's reaction: no sample for --pose-timeout, then LAND where it is (exit 11)
    rc, summary, err, _, modes = fly(tmp_path, stop_after_rows=150, sim_params=("SIM_EXTNAV_LOSS_S=10",))
    assert rc == 11, err
    assert summary["end_reason"].startswith("vehicle pose lost: no sample from --vehicle-pose"), summary
    assert summary["final_mode"] == "LAND" and modes[-1] == 9, modes  # LAND, by apf-gcs's command


def test_a_pose_that_stops_in_flight_under_the_autopilots_faster_failsafe_is_its_takeover(tmp_path):
    # the autopilot's reaction, when it acts first (its EKF failsafe: LAND): a takeover, quoting it (exit 5)
    rc, summary, err, _, modes = fly(tmp_path, "--pose-timeout", "10", stop_after_rows=150,
                                     sim_params=("SIM_EXTNAV_LOSS_S=0.3",))
    assert rc == 5, err
    assert summary["end_reason"] == "pilot took over", summary
    assert "EKF Failsafe: changed to LAND Mode" in summary["error"], summary
    assert modes[-1] == 9, modes


def test_a_motion_capture_body_is_a_target_too(tmp_path):
    # the same sources serve --target: libmotioncapture's mock system, one body 2 m east, 1 m north, 1.5 m up
    pytest.importorskip("motioncapture", reason="the motioncapture package (apf-gcs[mocap], in [test])")
    # (a feed's target paces the flight by the wall: no lockstep)
    rc, summary, err = soundly(lambda speedup: finish(gcs("--target", "mocap:mock:pad(2,1,1.5,1,0,0,0):pad",
                                                          "--duration", "20", "--speedup", str(speedup),
                                                          log_dir=tmp_path)), 10)
    assert rc == 0, err
    assert summary["end_reason"] == "mission complete" and summary["target_stats"]["accepted"] > 100
    rows = list(csv.DictReader((tmp_path / "mocap.csv").open()))
    first, last = rows[0], rows[-1]
    assert (float(first["target_e_m"]), float(first["target_n_m"]), float(first["target_u_m"])) == (2.0, 1.0, 1.5)
    assert math.dist((float(last["drone_e_m"]), float(last["drone_n_m"])), (2.0, 1.0)) < 0.3, last  # there


def test_a_target_and_a_pose_on_one_port_is_a_one_line_error(tmp_path):
    rc, summary, err = finish(gcs("--target", "lps:127.0.0.1:5999", "--vehicle-pose", "lps:127.0.0.1:5999",
                                  log_dir=tmp_path), timeout_s=30)
    assert rc == 2 and err.strip().count("\n") == 0 and "both listen on port 5999" in err, err


def test_check_forwards_the_pose_and_shows_the_estimate_take_it_without_arming(tmp_path):
    port, pose_port = free_udp_port(), free_udp_port()
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{port}", "--speedup", str(SPEEDUP), "--param", "SIM_GPS_ENABLE=0",
                  "--param", "SIM_PREARM_S=1", "--param", "SIM_BOOT_S=0.5")
    obs = Observer(f"udpout:127.0.0.1:{port}")
    try:
        obs.wait(lambda o: "HEARTBEAT" in o.last, 10, "apf-sim's heartbeat")
        mocap = MocapStandin(obs, "ardupilot", pose_port, SPEEDUP)
        try:
            r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", f"udpout:127.0.0.1:{port}", "--check",
                                "--json", "--speedup", str(SPEEDUP), "--vehicle-pose", f"lps:127.0.0.1:{pose_port}",
                                "--log-dir", str(tmp_path)], capture_output=True, text=True, timeout=60)
        finally:
            mocap.close()
        armed = obs.armed_ever
    finally:
        obs.close()
        stop(vehicle)
    rows = {row["item"]: row for row in json.loads(r.stdout)["rows"]}
    assert rows["vehicle pose"]["state"] == "ok", rows["vehicle pose"]  # apf-sim's estimate is what was forwarded
    assert rows["position estimate"]["state"] == "ok" and not armed


def test_a_flight_on_the_vehicle_pose_ends_landed_never_held_on_a_pose_that_stops_with_apf_gcs(tmp_path):
    rc, summary, err, _, modes = fly(tmp_path, "--duration", "15", "--end", "hold")
    assert rc == 0 and "ends landed, not held" in err, err
    assert summary["final_armed"] is False and modes[-1] == 9, (summary["final_mode"], modes)  # LAND, disarmed
