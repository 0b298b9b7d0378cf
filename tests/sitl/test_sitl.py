"""The real-autopilot tier: apf-gcs against ArduCopter SITL and PX4 SITL, from
a cold boot. Skipped, with the reason, where the SITLs are not found
(tests/sitl.py says where it looks)."""

import hashlib
import os
import signal
import time

import pytest

from apf_gcs.mavlink.autopilots import ARDUPILOT, PX4
from apf_gcs.mavlink.dialect import mavutil
from apf_gcs.mavlink.peers import signing_timestamp_now
from apf_gcs.testing.procs import MISSION_DIR, SITL_MISSIONS, TRACK_S, finish, gcs, offline_metrics, wait_for_rows
from apf_gcs.testing.relay import Relay, TakeOffsLostUntilAutoDisarm
from apf_gcs.testing.sitl import Observer, flown, start

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# PX4 SIH at 5: at 10 on two cores its own loops starve and it flies wide (the rectangle's RMS 0.7-3.6 m
# on 2026-12-17, against 0.1 at 5); ArduCopter SITL keeps up at 10
SPEEDUP = {"ardupilot": 10, "px4": 5}
ALT_OFFSET = {"ardupilot": 0.0, "px4": 2.5}  # PX4's height estimate wanders (its README)
ENVELOPE_STATS = ("fence_breach", "diverged", "battery_land", "autopilot_fence", "autopilot_failsafe")


def fly_on(sitl, kind, tmp_path, *extra, mission="circle", timeout_s=180):
    return gcs("--connect", sitl.connect, *sitl.failsafe_flags,
               "--sysid", str(sitl.sysid), "--mission", str(MISSION_DIR / f"{mission}.yaml"),
               "--speedup", str(sitl.speedup), "--alt-offset", str(ALT_OFFSET[kind]), *extra, log_dir=tmp_path)


def no_alarm(summary) -> list[str]:
    """The envelope's verdicts of a flight (none, on any flight that should simply fly)."""
    return [k for k in summary["flight_stats"] if k.startswith(ENVELOPE_STATS)]


# the defaults on a real autopilot: the preview law in attitude output through the multirotor stage
# (docs/laws.md; the figures of benchmarks/studies/defaults.py). RMS bounds about twice what was flown
# (ArduCopter 0.02-0.05 m, PX4 0.05-0.12 m over the four missions), the peak bound the 0.4 m of
# attitude output's bar: a sign slip, a tilt read as a speed or a lost feed-forward exceeds them.
DEFAULT_BOUNDS_M = {"ardupilot": (0.1, 0.4), "px4": (0.25, 0.4)}


@pytest.mark.parametrize("mission", SITL_MISSIONS)
@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_every_mission_flies_end_to_end_from_a_cold_boot_with_the_defaults(tmp_path, kind, mission, need_sitl):
    need_sitl(kind)
    # the ends that leave the vehicle to the autopilot: its landing, or its return to launch (the hold, BRAKE or
    # LOITER, ends the feed's formation, the wind's flights and an aborted landing)
    end = "land" if mission in ("rectangle", "triangle") else "rtl"
    # the rectangle's flight reads the boot as it happens (ArduCopter's revert to STABILIZE as it ends); the
    # other missions' ArduCopter boots at speed, ready to arm, when apf-gcs connects (testing/sitl.py)
    rc, summary, err = flown(kind, SPEEDUP[kind], 1, lambda sitl: finish(
        fly_on(sitl, kind, tmp_path, "--end", end, "--duration", f"{TRACK_S:g}", mission=mission), timeout_s=240),
        watch_boot=mission == "rectangle")
    assert rc == 0, err
    assert summary["end_reason"] == "mission complete" and no_alarm(summary) == []
    assert summary["autopilot"] == ("ArduPilot" if kind == "ardupilot" else "PX4")
    assert (summary["law"], summary["output"], summary["airframe"]) == ("preview", "attitude", "multirotor")
    assert summary["choice"].startswith("law preview, attitude output: ")  # said first, with why
    # all of it, on the vehicle's clock, short at most by the longest gap the schedule allowed (beside two busy
    # loops and the loopback tier, PX4's last rows came 69.41 s in: a 2.0 s gap, within its timeout's 5 s)
    assert summary["window_to_s"] >= TRACK_S - max(0.1, summary["schedule"]["longest_gap_s"]), summary["schedule"]
    profile = ARDUPILOT if kind == "ardupilot" else PX4
    if end == "land":  # landed and disarmed (PX4's HEARTBEAT may then read OFFBOARD again)
        assert summary["final_armed"] is False
    else:  # flying home on its own: apf-gcs commands no more
        assert (summary["final_mode"], summary["final_armed"]) == (profile.rtl_mode, True)
    rms_bound, peak_bound = DEFAULT_BOUNDS_M[kind]
    assert summary["rms_error_m"] <= rms_bound, summary["rms_error_m"]
    assert summary["max_horizontal_error_m"] <= peak_bound, summary["max_horizontal_error_m"]


def test_the_papers_configuration_is_one_flag_away_and_flies_like_the_offline_loop(tmp_path, need_sitl):
    # --paper: the paper's law in velocity output, as the bundled AR Drone flies by default
    need_sitl("ardupilot")
    rc, summary, err = flown("ardupilot", SPEEDUP["ardupilot"], 7, lambda sitl: finish(
        fly_on(sitl, "ardupilot", tmp_path, "--paper", "--duration", f"{TRACK_S:g}", mission="rectangle"),
        timeout_s=240))
    assert rc == 0 and summary["end_reason"] == "mission complete" and no_alarm(summary) == [], err
    assert (summary["law"], summary["output"]) == ("paper", "velocity")
    offline = offline_metrics(MISSION_DIR / "rectangle.yaml", TRACK_S, output="velocity").rms_error_m
    assert summary["rms_error_m"] <= 1.6 * offline, (summary["rms_error_m"], offline)


def test_ardupilot_stops_on_guid_timeout_when_the_stream_stalls_and_apf_gcs_resumes_slipped(tmp_path, need_sitl):
    need_sitl("ardupilot")
    with start("ardupilot", 10, instance=2, observer=True) as sitl:
        obs = Observer(sitl.observer_url)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            obs.request("LOCAL_POSITION_NED", 10)
            # velocity output: GUIDED's velocity timeout brakes to a stop (an attitude target's timeout only
            # levels the vehicle, which coasts on: 0.25-0.27 m/s 8 s later)
            flight = fly_on(sitl, "ardupilot", tmp_path, "--duration", "120", "--output", "velocity")
            wait_for_rows(tmp_path / "circle.csv", 400, flight)
            obs.wait(lambda o: "LOCAL_POSITION_NED" in o.last, 30, "the vehicle's position")
            os.kill(flight.pid, signal.SIGSTOP)  # the stream stops; the vehicle's GUID_TIMEOUT is 3 s
            t0 = obs.last["LOCAL_POSITION_NED"].time_boot_ms
            obs.wait(lambda o: o.last["LOCAL_POSITION_NED"].time_boot_ms > t0 + 8000, 30, "8 s of vehicle time")
            p = obs.last["LOCAL_POSITION_NED"]
            speed = (p.vx ** 2 + p.vy ** 2) ** 0.5
            os.kill(flight.pid, signal.SIGCONT)
            rc, summary, err = finish(flight, timeout_s=120)
        finally:
            obs.close()
    assert speed < 0.15, speed  # it stopped by itself, in GUIDED
    # and tracked again once the stream came back, to the mission's end; but it flew past GUID_TIMEOUT on one
    # setpoint, so the run is no measurement: "schedule slipped", never "mission complete"
    assert rc == 14 and summary["end_reason"] == "schedule slipped", err
    assert "schedule slipped: the vehicle flew " in err and "(bound 3 s, the autopilot's setpoint timeout)" in err
    assert summary["schedule"]["stalls"] == 1 and summary["setpoints"] >= 0.9 * 120 * 20


def test_px4s_offboard_failsafe_ends_the_flight_as_a_takeover(tmp_path, need_sitl):
    need_sitl("px4")

    def stall(sitl):
        flight = fly_on(sitl, "px4", tmp_path, "--duration", "120")
        wait_for_rows(tmp_path / "circle.csv", 200, flight)
        os.kill(flight.pid, signal.SIGSTOP)
        time.sleep(3.0)  # the condition itself: no setpoints for ~15 s of vehicle time (COM_OF_LOSS_T, scaled)
        os.kill(flight.pid, signal.SIGCONT)
        return finish(flight, timeout_s=60)

    # (at speed-up 10, beside the suite's other worker, PX4 once lost its offboard signal 10.8 s into the run,
    # before the stall: exit 5 before the test had done anything)
    rc, summary, err = flown("px4", SPEEDUP["px4"], 2, stall)
    assert rc == 5, err
    # PX4's failsafe took the vehicle: out of OFFBOARD, or (once it has landed by itself,
    # when its HEARTBEAT may read OFFBOARD again) disarmed
    assert "the vehicle left OFFBOARD for " in err or "the vehicle was disarmed" in err, err
    assert summary["end_reason"] == "pilot took over"


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_mode_changed_by_someone_else_is_a_takeover(tmp_path, kind, need_sitl):
    need_sitl(kind)
    profile = ARDUPILOT if kind == "ardupilot" else PX4

    def fly(sitl):
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        log_dir = tmp_path / f"speedup-{sitl.speedup}"
        try:
            flight = fly_on(sitl, kind, log_dir, "--duration", "120")
            try:
                wait_for_rows(log_dir / "circle.csv", 200, flight)
            except AssertionError:
                if flight.returncode != 14:
                    raise
                return finish(flight, timeout_s=10)  # slipped before the mode change: flown again (flown)
            params = profile.set_mode_params(profile.hold_mode)
            obs.conn.mav.command_long_send(obs.sysid, 1, 176, 0, *params, 0, 0, 0, 0)  # the pilot: hold
            return finish(flight, timeout_s=60)
        finally:
            obs.close()

    rc, summary, err = flown(kind, SPEEDUP[kind], 3, fly, observer=True)
    assert rc == 5, err
    assert f"left {profile.tracking_mode} for {profile.hold_mode}" in err


def test_an_ardupilot_that_never_gets_a_position_is_never_armed(tmp_path, need_sitl):
    need_sitl("ardupilot")
    with start("ardupilot", 10, instance=4, observer=True, watch_boot=True) as sitl:
        obs = Observer(sitl.observer_url)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            obs.conn.mav.param_set_send(1, 1, b"SIM_GPS1_ENABLE", 0, 2)  # no GPS: the EKF never has a position
            obs.wait(lambda o: "PARAM_VALUE" in o.last, 30, "the parameter's answer")
            rc, summary, err = finish(fly_on(sitl, "ardupilot", tmp_path, "--ready-timeout", "90"), timeout_s=120)
            armed_seen = obs.armed_ever
        finally:
            obs.close()
    assert rc == 4, err
    assert "not ready after 90 s: waiting for a position estimate (LOCAL_POSITION_NED)" in err
    assert summary["end_reason"] == "VehicleNotReady" and not armed_seen


def test_an_arducopter_that_disarms_itself_while_its_take_off_is_lost_is_armed_again_and_flies(tmp_path, need_sitl):
    """A lossy link holds NAV_TAKEOFF back past DISARM_DELAY (10 s armed on the ground): ArduCopter disarms
    itself, and apf-gcs arms it again, as it does on apf-sim (a CI run's 20 %-loss flight once ended 'pilot
    took over' there). Every take-off is lost until the vehicle has disarmed itself."""
    need_sitl("ardupilot")
    losses = TakeOffsLostUntilAutoDisarm()
    # speed-up 3: the relay's thread shares the cores with the SITL and apf-gcs (at 5, beside two soaks of
    # apf-gcs, the flight's schedule slipped: 78 of 321 periods late, exit 14). --max-late 1: on a busy machine
    # the relay forwards in bursts (a fresh clone's suite: 97 of 472 periods late, exit 14): this test is of
    # the re-arm, not of the schedule (test_sitl_safety.py's estimate jump says the same)
    with start("ardupilot", 3, instance=5) as sitl, Relay(sitl.connect, losses) as relay:
        rc, summary, err = finish(gcs("--connect", relay.connect, *sitl.failsafe_flags,
                                      "--mission", str(MISSION_DIR / "circle.yaml"), "--max-late", "1",
                                      "--speedup", "3", "--duration", "30", log_dir=tmp_path), timeout_s=180)
    assert losses.auto_disarmed and losses.lost >= 2, vars(losses)
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert summary["flight_stats"]["rearms_after_auto_disarm"] == 1
    assert "disarmed itself on the ground before its take-off; arming again" in err
    # it flew the mission, tracking: a bound on "tracking", not a figure (the relay's bursts, which --max-late 1
    # lets through, once made it 0.19 m beside a fresh clone's suite)
    assert summary["final_armed"] is True and summary["rms_error_m"] < 0.3


def test_mavlink2_signing_interoperates_with_ardupilot(tmp_path, need_sitl):
    """Set up ArduPilot's signing with SETUP_SIGNING (over SERIAL0, which it trusts), then:
    unsigned, apf-gcs is obeyed in nothing (SERIAL2); with the key, it flies (SERIAL1)."""
    need_sitl("ardupilot")
    key = hashlib.sha256(b"apf-gcs signing test").digest()
    (tmp_path / "signing.key").write_bytes(key)
    with start("ardupilot", 10, instance=5, observer=True) as sitl:
        obs = Observer(sitl.observer_url)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            obs.conn.mav.setup_signing_send(1, 1, list(key), signing_timestamp_now())
            obs.wait(lambda o: o.last["HEARTBEAT"].get_msgbuf()[2] & mavutil.mavlink.MAVLINK_IFLAG_SIGNED, 30,
                     "a signed heartbeat")
            serial2 = sitl.connect.rsplit(":", 1)[0] + f":{int(sitl.connect.rsplit(':', 1)[1]) + 1}"
            rc, summary, err = finish(gcs("--connect", serial2, *sitl.failsafe_flags,
                                          "--mission", str(MISSION_DIR / "circle.yaml"),
                                          "--speedup", "10", "--ready-timeout", "20", "--duration", "5",
                                          log_dir=tmp_path / "unsigned"), timeout_s=120)
            assert rc == 4 and not obs.armed_ever and ARDUPILOT.mode_number("GUIDED") not in obs.modes, err
            # said at the first request's end, naming the flag (not a parameter that could not be read)
            assert ("the vehicle signs its MAVLink (MAVLink 2 signing) and answered no unsigned command "
                    "(SET_MESSAGE_INTERVAL(LOCAL_POSITION_NED)): give its key with --signing-key") in err, err
            # (--max-late 1: this flight's point is the signing; a loaded machine's late periods are the
            # schedule's tests', which judge them)
            rc, summary, err = finish(fly_on(sitl, "ardupilot", tmp_path / "signed", "--duration", "10",
                                             "--signing-key", str(tmp_path / "signing.key"), "--max-late", "1"),
                                      timeout_s=120)
        finally:
            obs.close()
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    # every frame of ArduPilot's own was well signed; what was refused came from the observer (system
    # 250, unsigned on SERIAL0), which ArduPilot forwards to its other links as it received them
    refused = {k: n for k, n in summary["link_stats"].items() if k.startswith("rejected_signature_from_")}
    assert set(refused) <= {"rejected_signature_from_250"}, refused


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_check_reads_a_real_autopilots_readiness_until_ready_and_never_arms_it(tmp_path, kind, need_sitl):
    import json
    import subprocess
    import sys

    from apf_gcs.testing.procs import tlog_messages

    need_sitl(kind)

    def checks(sitl):
        reports = []
        deadline = time.monotonic() + 120  # a cold boot: ArduCopter's EKF takes ~40 s of its time
        while time.monotonic() < deadline:
            r = subprocess.run([sys.executable, "-m", "apf_gcs", "--check", "--connect", sitl.connect, "--sysid",
                                str(sitl.sysid), "--json", "--log-dir", str(tmp_path / f"check{len(reports)}")],
                               capture_output=True, text=True, timeout=60)
            assert r.returncode in (0, 4), r.stderr  # ready, or not yet: never an error
            reports.append((r.returncode, json.loads(r.stdout)))
            if r.returncode == 0:
                break
        return reports

    reports = flown(kind, SPEEDUP[kind], 6, checks, watch_boot=True)  # not ready, then ready
    code, report = reports[-1]
    assert code == 0 and report["ready"], reports
    rows = {row["item"]: row for row in report["rows"]}
    profile = ARDUPILOT if kind == "ardupilot" else PX4
    assert rows["autopilot"]["detail"].startswith(profile.name + " ")
    assert rows["autopilot"]["detail"] != profile.name + " (version not reported)"
    assert rows[profile.setpoint_timeout_param]["state"] == "ok"
    for name in profile.failsafe_params:  # every failsafe parameter read back with its value
        assert rows[name]["detail"][0].isdigit(), rows[name]
    # the envelope's view: the charge (SITL's batteries start full) and the autopilot's own fence, read
    # back: off on ArduCopter (FENCE_ENABLE 0); on PX4, GF_ACTION set but no distance
    assert rows["battery"]["state"] == "ok" and rows["battery"]["detail"].startswith("100 %"), rows["battery"]
    fence = rows["autopilot fence"]["detail"]
    assert fence.startswith("off (FENCE_ENABLE 0)") if kind == "ardupilot" else (
        fence.startswith("GF_ACTION ") and "but no radius or ceiling (GF_MAX_HOR_DIST and GF_MAX_VER_DIST 0" in fence)
    for k in range(len(reports)):  # no check armed it, changed its mode or took off
        msgs = tlog_messages(tmp_path / f"check{k}" / "check.tlog")
        sent = {m.command for m in msgs if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == 255}
        assert sent <= {mavlink_cmd("SET_MESSAGE_INTERVAL"), mavlink_cmd("REQUEST_MESSAGE")}, sent
        assert not any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sitl_sysid(kind)
                       and m.base_mode & 128 for m in msgs)


def mavlink_cmd(name: str) -> int:
    return getattr(mavutil.mavlink, f"MAV_CMD_{name}")


def sitl_sysid(kind: str, instance: int = 6) -> int:
    return 1 if kind == "ardupilot" else instance + 1


# the paper's law in attitude output on the rectangle (benchmarks/sitl_attitude.py, in docs/laws.md): RMS
# ArduCopter 0.10, PX4 0.12 m; the bounds about twice that. It has no anticipation of a corner (0.38-0.44 m
# at the rectangle's). The preview law, the default, is every mission's test above.
PAPER_ATTITUDE_BOUNDS_M = {"ardupilot": (0.2, 1.0), "px4": (0.25, 1.0)}


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_the_papers_law_in_attitude_output_flies_a_real_multirotor_with_a_velocity_loop(tmp_path, kind, need_sitl):
    # the multirotor stage (the default for a vehicle that is not the bundled AR Drone): before it, a
    # held tilt made ArduCopter accelerate away (RMS 1.67 m, 7 m up on the circle). PX4 flies with the
    # cap on |V_Cr(x,y)| the paper says to set "relative to the maximum horizontal speed of the tracked
    # point": its velocity loop on the SIH airframe flies 0.66-0.76 of the command (its README)
    need_sitl(kind)
    cap = ("--vcr-limit", "1.5") if kind == "px4" else ()
    rc, summary, err = flown(kind, SPEEDUP[kind], 7, lambda sitl: finish(
        fly_on(sitl, kind, tmp_path, "--law", "paper", *cap, "--duration", f"{TRACK_S:g}", mission="rectangle"),
        timeout_s=240))
    assert rc == 0, err
    assert summary["airframe"] == "multirotor" and summary["end_reason"] == "mission complete"
    assert (summary["law"], summary["output"]) == ("paper", "attitude") and no_alarm(summary) == []
    assert summary["window_to_s"] >= TRACK_S - 0.1
    rms_bound, peak_bound = PAPER_ATTITUDE_BOUNDS_M[kind]
    assert summary["rms_error_m"] <= rms_bound, summary["rms_error_m"]
    assert summary["max_horizontal_error_m"] <= peak_bound
