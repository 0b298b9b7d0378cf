"""The safety envelope in flight (flight/guard.py), in-process against the scripted
vehicle on a virtual clock: each rule fires when it should, with its exit code,
its reason and its end action, and stays quiet when it should."""

from __future__ import annotations

import math
import re

import pytest

from apf_gcs.core.envelope import BatteryRule, WatchdogParams
from apf_gcs.core.errors import BatteryLow, FenceBreached, PilotTookOver, TrackingDiverged
from apf_gcs.core.fence import Fence
from apf_gcs.flight.machine import Flight, Say, SendCommand
from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.fakevehicle import FakeVehicle, MovingTarget, StillTarget, config, fly


def modes_asked(vehicle) -> list[str]:
    return [a.name for _, a in vehicle.sent if isinstance(a, SendCommand) and a.name.startswith("DO_SET_MODE")]


def said(vehicle) -> list[str]:
    return [a.text for _, a in vehicle.sent if isinstance(a, Say)]


WINDY = dict(fence=Fence(radius_m=20.0), duration_s=200.0)


@pytest.mark.parametrize("action, mode", [("hold", "BRAKE"), ("land", "LAND"), ("rtl", "RTL")])
def test_that_a_wind_the_law_cannot_beat_is_a_divergence_long_before_the_fence(action, mode):
    # the paper's law in velocity output asks for at most 1 m/s: a 2 m/s wind carries it off at 1 m/s
    v = FakeVehicle("ardupilot")
    v.wind_enu = (2.0, 0.0, 0.0)
    f = fly(Flight(config(**WINDY, fence_action=action), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, TrackingDiverged) and f.outcome.exit_code == 8, f.outcome
    assert f.outcome.reason.startswith("diverging: ") and "falling back at" in f.outcome.reason
    assert math.hypot(v.pos[0], v.pos[1]) < 10.0  # well inside the 20 m fence
    assert modes_asked(v)[-1] == f"DO_SET_MODE({mode})"
    if action == "land":  # landed there, and the flight waited for the disarm
        assert not v.armed and v.pos[2] == 0.0
    else:  # holding there, or on its way home: the autopilot has it, in its own mode
        assert v.armed and v.mode == v.profile.mode_number(mode)


def test_that_without_the_watchdog_the_fence_stops_the_vehicle_at_the_wall():
    v = FakeVehicle("ardupilot")
    v.wind_enu = (2.0, 0.0, 0.0)
    f = fly(Flight(config(**WINDY, watchdog=None), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, FenceBreached) and f.outcome.exit_code == 7, f.outcome
    assert f.outcome.reason.startswith("fence breach") and "the fence is 20 m" in f.outcome.reason
    assert 18.0 < math.hypot(v.pos[0], v.pos[1]) < 22.0  # stopped at the wall
    assert v.mode == v.profile.mode_number("BRAKE")


def test_that_a_stuck_output_is_a_divergence():
    v = FakeVehicle("ardupilot")
    v.obeys_setpoints = False  # setpoints ignored once it is up: it hovers where it took off
    f = fly(Flight(config(duration_s=200.0), MovingTarget(0.7)), v, speedup=10)
    assert isinstance(f.outcome.error, TrackingDiverged) and f.outcome.exit_code == 8, f.outcome


def test_that_a_target_faster_than_the_vehicle_is_a_warning_then_a_divergence():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(duration_s=200.0), MovingTarget(3.0)), v, speedup=10)
    warnings = [s for s in said(v) if "faster than the vehicle can fly" in s]
    assert len(warnings) == 1 and "3.0 m/s" in warnings[0] and "1 m/s" in warnings[0]
    assert isinstance(f.outcome.error, TrackingDiverged), f.outcome
    assert re.search(r"falling back at (1\.9|2\.0) m/s", f.outcome.reason), f.outcome.reason  # 3 - 1 m/s


def test_that_px4s_own_speed_limit_is_the_one_warned_of_when_it_is_the_lower():
    # MPC_XY_VEL_MAX holds PX4's velocity setpoints (a 6 m/s setpoint flew 1.5 m/s with it at 2 on SITL);
    # ArduCopter's GUIDED has no such limit, so none is read from it
    from apf_gcs.core.law import LawParams

    v = FakeVehicle("px4")
    v.params = {"MPC_XY_VEL_MAX": 2.0}
    fly(Flight(config(duration_s=20.0, law=LawParams(vcr_limit_m_s=5.0)), MovingTarget(3.0)), v, speedup=10)
    assert [s for s in said(v) if "faster than the vehicle can fly" in s] == [
        "warning: the target moves at 3.0 m/s, faster than the vehicle can fly here (2 m/s: the vehicle's "
        "MPC_XY_VEL_MAX); it will fall behind"]
    v = FakeVehicle("ardupilot")
    v.params = {"WPNAV_SPEED": 200.0}
    fly(Flight(config(duration_s=20.0, law=LawParams(vcr_limit_m_s=5.0)), MovingTarget(3.0)), v, speedup=10)
    assert not [s for s in said(v) if "faster than the vehicle can fly" in s]


def test_that_a_catch_up_from_afar_is_not_a_divergence():
    # the target stands 12 m away: the error is above the bound for 11 s, but it shrinks all the way
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(duration_s=40.0), StillTarget((12.0, 0.4, 1.2))), v, speedup=10)
    assert f.outcome.reason == "mission complete" and f.outcome.exit_code == 0, f.outcome
    assert math.dist(v.pos, (12.0, 0.4, 1.2)) < 0.2


def test_that_a_vehicle_held_far_by_the_fence_is_not_a_divergence():
    # the target outside the fence is tracked at the wall: the error to it is the watchdog's, not to the target
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(duration_s=60.0, fence=Fence(radius_m=5.0)), StillTarget((15.0, 0.4, 1.2))), v, speedup=10)
    assert f.outcome.reason == "mission complete" and f.outcome.exit_code == 0, f.outcome
    assert f.stats["target_outside_fence"] > 100 and math.hypot(v.pos[0], v.pos[1]) < 5.5


def test_that_a_low_battery_lands_and_a_lower_one_is_warned_of_once():
    v = FakeVehicle("ardupilot")
    v.battery_drain_pct_s = 4.0  # 100 % to 15 % in about 21 s of flight
    f = fly(Flight(config(duration_s=100.0, battery=BatteryRule(warn_pct=40.0, land_pct=15.0)), StillTarget()), v,
            speedup=10)
    assert isinstance(f.outcome.error, BatteryLow) and f.outcome.exit_code == 9, f.outcome
    assert f.outcome.reason.startswith("battery low: 1") and "landing" in f.outcome.reason
    assert modes_asked(v)[-1] == "DO_SET_MODE(LAND)" and not v.armed
    assert sum("battery at" in s for s in said(v)) == 1


def test_that_a_vehicle_whose_battery_is_already_low_is_not_flown():
    v = FakeVehicle("ardupilot")
    v.battery_pct = 10.0
    f = fly(Flight(config(ready_timeout_s=20.0), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 4 and "a battery above --battery-land 15 % (now 10 %)" in str(f.outcome.error)
    assert not [n for n in modes_asked(v)]


@pytest.mark.parametrize("fault", ["statustext", "critical"])
def test_that_the_autopilots_own_failsafe_ends_the_track_as_a_takeover_with_its_words(fault):
    v = FakeVehicle("ardupilot")

    def failsafe(flight, vehicle):
        if flight.stats["setpoints"] >= 60 and not vehicle.critical and "fs" not in flight.stats:
            flight.stats["fs"] = 1
            if fault == "statustext":
                vehicle.statustext.append("EKF Failsafe: changed to LAND")
            else:
                vehicle.critical = True
        return False

    f = fly(Flight(config(duration_s=60.0), StillTarget()), v, speedup=10, until=failsafe)
    assert isinstance(f.outcome.error, PilotTookOver) and f.outcome.exit_code == 5, f.outcome
    assert "the autopilot's failsafe: " + ("EKF Failsafe" if fault == "statustext" else "MAV_STATE_CRITICAL") in str(
        f.outcome.error)


def test_that_a_mode_changed_by_a_failsafe_names_the_failsafe():
    v = FakeVehicle("ardupilot")

    def fence(flight, vehicle):
        if flight.stats["setpoints"] >= 60 and vehicle.mode != vehicle.profile.mode_number("RTL"):
            vehicle.statustext.append("Fence Breached")
            vehicle.mode = vehicle.profile.mode_number("RTL")
        return False

    f = fly(Flight(config(duration_s=60.0), StillTarget()), v, speedup=10, until=fence)
    assert "left GUIDED for RTL (the autopilot says: Fence Breached)" in str(f.outcome.error)


@pytest.mark.parametrize("acts", [True, False], ids=["it-acts", "it-reports"])
def test_that_the_autopilots_own_fence_breached_is_a_takeover_if_it_acts_and_our_fence_action_if_not(acts):
    # FENCE_STATUS comes before the HEARTBEAT that shows the autopilot's FENCE_ACTION (ArduCopter: RTL);
    # with FENCE_ACTION 0 (report only) nothing changes, and apf-gcs ends the track as its own fence would
    from apf_gcs.mavlink import telemetry as tm

    v = FakeVehicle("ardupilot")
    v.fence_status = tm.FenceStatus(False, 0, 0)

    def breach(flight, vehicle):
        if flight.stats["setpoints"] >= 60 and not vehicle.fence_status.breached:
            vehicle.fence_status = tm.FenceStatus(True, 1, mavlink.FENCE_BREACH_BOUNDARY)
            if acts:
                vehicle.mode = vehicle.profile.mode_number("RTL")
        return False

    f = fly(Flight(config(duration_s=60.0), StillTarget()), v, speedup=10, until=breach)
    if acts:
        assert isinstance(f.outcome.error, PilotTookOver), f.outcome
        assert "left GUIDED for RTL (the autopilot says: its own fence: breached fence boundary)" in str(
            f.outcome.error)
        assert modes_asked(v) == ["DO_SET_MODE(GUIDED)"]  # nothing asked of it after its RTL
    else:
        assert isinstance(f.outcome.error, FenceBreached) and f.outcome.exit_code == 7, f.outcome
        assert f.outcome.reason == "fence breached: the autopilot's, its own fence: breached fence boundary (it did " \
                                   "not act)"
        assert modes_asked(v)[-1] == "DO_SET_MODE(BRAKE)" and v.mode == v.profile.mode_number("BRAKE")


def test_that_an_autopilot_fence_smaller_than_ours_is_a_warning_and_an_off_one_a_note():
    v = FakeVehicle("ardupilot")
    v.params = {"FENCE_ENABLE": 1.0, "FENCE_RADIUS": 30.0, "FENCE_ALT_MAX": 100.0, "WPNAV_SPEED": 500.0}
    fly(Flight(config(fence=Fence()), StillTarget()), v, speedup=10)
    assert [s for s in said(v) if "larger than the autopilot's own" in s] == [
        "warning: apf-gcs's fence is larger than the autopilot's own (radius 50 m > the autopilot's 30 m): the "
        "autopilot's acts first"]
    v = FakeVehicle("ardupilot")
    v.params = {"FENCE_ENABLE": 0.0, "FENCE_RADIUS": 30.0, "FENCE_ALT_MAX": 100.0}
    fly(Flight(config(fence=Fence()), StillTarget()), v, speedup=10)
    assert any("the autopilot's own fence is off or has no distance (FENCE_ENABLE/FENCE_RADIUS/FENCE_ALT_MAX)" in s
               for s in said(v))


def test_that_the_flight_says_first_which_law_and_output_and_why():
    v = FakeVehicle("ardupilot")
    fly(Flight(config(choice="law preview, attitude output: the defaults for a real vehicle"), StillTarget()), v,
        speedup=10)
    assert said(v)[0] == "law preview, attitude output: the defaults for a real vehicle"


def test_that_the_watchdog_can_be_made_as_strict_as_the_user_wants():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(duration_s=60.0, watchdog=WatchdogParams(max_error_m=0.1, max_error_s=0.5)),
                   StillTarget((3.0, 0.4, 1.2))), v, speedup=10)
    assert f.outcome.exit_code == 0  # a closing error is never "far and not closing"
    v = FakeVehicle("ardupilot")
    v.wind_enu = (0.8, 0.0, 0.0)  # the law holds against it, 0.1-0.4 m off: above a 0.1 m bound, not closing
    f = fly(Flight(config(duration_s=60.0, watchdog=WatchdogParams(max_error_m=0.1, max_error_s=0.5)),
                   StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, TrackingDiverged) and "not closing" in f.outcome.reason


def test_that_a_stall_of_our_own_is_no_divergence_and_the_track_resumes():
    # apf-gcs stops for 3 s of wall time (30 s of the vehicle's): ArduPilot stops on GUID_TIMEOUT while the
    # target flies on 21 m; the backlog read after the stall shows that gap growing, but the vehicle did
    # not have those setpoints, so the watchdog gives no verdict on them, and the catch-up closes it
    from apf_gcs.testing.fakevehicle import FakeVehicle as Fake

    done = []

    def stall(flight, vehicle):
        if not done and flight.stats["setpoints"] >= 100:
            done.append(True)
            return 3.0
        return 0.0

    v = Fake("ardupilot")
    f = fly(Flight(config(duration_s=80.0, fence=Fence(radius_m=100.0)), MovingTarget(0.7)), v, speedup=10,
            stall=stall)
    # tracked to the end, no verdict of the watchdog's; but 30 s on one setpoint is no measurement (exit 14)
    assert done and f.outcome.reason == "schedule slipped" and f.outcome.exit_code == 14, f.outcome
    assert f.tracking_time_s >= 80.0
