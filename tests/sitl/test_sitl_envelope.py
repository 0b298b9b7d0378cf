"""The safety envelope against the real autopilots, from a cold boot: each rule
made to fire by a real cause in the SITL (wind it cannot beat, a second source
of setpoints, a battery that drains, the autopilot's own fence), and the
vehicle then watched through the simulator's truth (ArduCopter's SIM_STATE,
PX4 SIH's HIL_STATE_QUATERNION), not only through the estimate apf-gcs saw."""

import time

import pytest

from apf_gcs.testing.procs import MISSION_DIR, finish, gcs, wait_for_rows
from apf_gcs.testing.sitl import Observer, Truth, start

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# PX4 SIH at 5: at 10 on two cores its own loops starve and it flies wide (0.7-3.6 m of RMS, a climb at
# 7 m/s in one flight on 2026-12-17); ArduCopter SITL keeps up at 10
SPEEDUP = {"ardupilot": 10, "px4": 5}
INSTANCE = 8
ALT_OFFSET = {"ardupilot": 0.0, "px4": 2.5}


def fly(sitl, kind, tmp_path, *flags, mission="rectangle"):
    return gcs("--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), "--mission",
               str(MISSION_DIR / f"{mission}.yaml"), "--speedup", str(sitl.speedup), "--alt-offset",
               str(ALT_OFFSET[kind]), *flags, log_dir=tmp_path)


# ArduCopter in a 10 m/s wind, its tilt held to 1 degree (--tilt-max): it cannot hold its place, so the
# track fails. With the watchdog it ends as a divergence, a few metres out; without it (--max-error 0)
# the vehicle's own fence ends it at the wall. Either way the vehicle is left in BRAKE, which holds it
# (ArduCopter's own tilt limit is 30 degrees), and the truth stays inside the fence and its margin.
@pytest.mark.parametrize(("flags", "rc_wanted", "reason"), [
    ((), 8, "diverging: "), (("--max-error", "0"), 7, "fence breach")], ids=["watchdog", "fence"])
def test_arducopter_in_wind_it_cannot_beat_ends_inside_the_fence(tmp_path, flags, rc_wanted, reason, need_sitl):
    need_sitl("ardupilot")
    with start("ardupilot", SPEEDUP["ardupilot"], INSTANCE, observer=True,
               params={"SIM_WIND_SPD": 10, "SIM_WIND_DIR": 250, "SIM_WIND_TURB": 0}) as sitl:
        obs = Observer(sitl.observer_url)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            truth = Truth(obs, "ardupilot")
            flight = fly(sitl, "ardupilot", tmp_path, "--tilt-max", "1", "--fence-radius", "15", "--duration", "120",
                         *flags)
            truth.follow(lambda: flight.poll() is not None, timeout_s=240)
            rc, summary, err = finish(flight)
            at_end = truth.farthest_m
            truth.watch(30, SPEEDUP["ardupilot"])  # half a minute of the autopilot's BRAKE in the wind
            mode, still_armed = obs.last["HEARTBEAT"].custom_mode, obs.armed
        finally:
            obs.close()
    assert rc == rc_wanted, err
    assert summary["end_reason"].startswith(reason) and summary["final_mode"] == "BRAKE"
    assert summary["farthest_from_home_m"] < 15.0 + 1.0 + 1.0 and at_end < 17.0
    assert (mode, still_armed) == (17, True) and truth.farthest_m < 17.0, truth.farthest_m


def test_px4_pushed_out_by_a_second_source_of_setpoints_is_stopped_at_its_fence_and_returns(tmp_path, need_sitl):
    # a second offboard source (a script left running, another companion) streams 4 m/s east: PX4 obeys
    # the newest setpoint of either, and the vehicle leaves the track. apf-gcs's fence sees its stopping
    # point outside and ends the track with --fence-action rtl: PX4's AUTO.RTL, home, landed.
    need_sitl("px4")
    with start("px4", SPEEDUP["px4"], INSTANCE, observer=True) as sitl:
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            truth = Truth(obs, "px4")
            # the watchdog off: pushed out at 4 m/s, it would often call the vehicle diverging first (exit 8,
            # the same action), and this test is the fence's (the watchdog's: the wind test above)
            flight = fly(sitl, "px4", tmp_path, "--fence-radius", "8", "--fence-action", "rtl", "--duration", "120",
                         "--max-error", "0", mission="circle")
            wait_for_rows(tmp_path / "circle.csv", 300, flight)
            deadline = time.monotonic() + 30
            while flight.poll() is None:
                assert time.monotonic() < deadline, "the track went on with the vehicle pushed out"
                obs.conn.mav.set_position_target_local_ned_send(0, sitl.sysid, 1, 1, 3527, 0, 0, 0, 0.0, 4.0, 0,
                                                                0, 0, 0, 0, 0)
                truth.distance_m()
                time.sleep(0.01)
            rc, summary, err = finish(flight)
            at_end = truth.farthest_m
            truth.follow(lambda: not obs.armed, timeout_s=120)  # PX4 flies home and lands by itself
            home_m = truth.distance_m()
        finally:
            obs.close()
    assert rc == 7, err
    assert summary["end_reason"].startswith("fence breach") and summary["final_mode"] == "RTL"
    assert at_end < 8.0 + 1.0 + 1.5, at_end
    assert home_m < 3.0, home_m  # home, by its own estimate (off the truth by 0.3 m, and RTL lands at speed)


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_draining_battery_warns_once_then_lands_with_exit_9(tmp_path, kind, need_sitl):
    # ArduCopter: remaining charge is counted in mAh, so a 600 mAh pack (BATT_CAPACITY) empties within
    # a minute of hover. PX4 SIH: SIM_BAT_DRAIN drains it in 60 s, down to SIM_BAT_MIN_PCT. PX4's own low
    # battery failsafe (BAT_LOW_THR, 15 %) would act first at the default --battery-land of 15 %: here
    # apf-gcs's is 20 %, above it.
    need_sitl(kind)
    params = {"BATT_CAPACITY": 600} if kind == "ardupilot" else {"SIM_BAT_DRAIN": 60, "SIM_BAT_MIN_PCT": 5}
    land = ("--battery-land", "20") if kind == "px4" else ()
    with start(kind, SPEEDUP[kind], INSTANCE, observer=True, params=params) as sitl:
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            rc, summary, err = finish(fly(sitl, kind, tmp_path, "--duration", "150", *land, mission="circle"),
                                      timeout_s=240)
            obs.wait(lambda o: not o.armed, 120, "the vehicle landed and disarmed")
        finally:
            obs.close()
    assert rc == 9, err
    assert summary["end_reason"].startswith("battery low: ") and err.count("warning: battery at") == 1
    assert summary["final_armed"] is False or summary["final_mode"] == "LAND"


def test_arducopters_own_fence_is_a_takeover_quoting_it_and_ours_larger_is_a_warning(tmp_path, need_sitl):
    # FENCE_RADIUS 5 m with FENCE_ACTION RTL: the rectangle's far corner is 7.9 m out. apf-gcs warns first
    # that its own fence (50 m) is larger; at the breach ArduCopter switches to RTL, and apf-gcs stops,
    # quoting FENCE_STATUS.
    need_sitl("ardupilot")
    params = {"FENCE_ENABLE": 1, "FENCE_TYPE": 2, "FENCE_RADIUS": 5, "FENCE_ACTION": 1}
    with start("ardupilot", SPEEDUP["ardupilot"], INSTANCE, params=params) as sitl:
        rc, summary, err = finish(fly(sitl, "ardupilot", tmp_path, "--duration", "120"), timeout_s=240)
    assert rc == 5, err
    assert "warning: apf-gcs's fence is larger than the autopilot's own (radius 50 m > the autopilot's 5 m)" in err
    assert "the vehicle left GUIDED for RTL (the autopilot says: its own fence: breached fence boundary)" in err
    assert summary["final_mode"] == "RTL"
