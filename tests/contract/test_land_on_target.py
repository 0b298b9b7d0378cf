"""Landing on the moving target (--end land-on-target) in flight, in-process against the scripted
vehicle on a virtual clock: a touchdown on a moving pad and apf-gcs's own forced disarm, and each
way a landing fails (the pad stops reporting, the pad outruns the gate) with its exit code, its
reason and the hold it leaves the vehicle in; a low battery lands on the pad."""

from __future__ import annotations

import math

from apf_gcs.core.errors import LandingAborted
from apf_gcs.core.landing import LandingParams
from apf_gcs.flight.machine import Flight, SendCommand
from apf_gcs.flight.phases.land_on_target import FORCE_DISARM
from apf_gcs.flight.targets import AbovePad, TargetBase, TargetSample
from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.fakevehicle import FakeVehicle, config, fly


class Pad(TargetBase):
    """A pad at ground level driving east from (1, 0.4) at ``speed`` m/s; ``lost_after_s`` of its own time
    it stops reporting; ``speed_up`` (when, to) changes its speed."""

    name = "pad"

    def __init__(self, speed: float, lost_after_s: float = math.inf, speed_up: tuple[float, float] | None = None):
        super().__init__()
        self.speed, self.lost_after_s, self.speed_up = speed, lost_after_s, speed_up
        self.t0: float | None = None

    def at(self, vehicle_time_s):
        """Its centre (E, N) and velocity: the fake vehicle's deck."""
        t = vehicle_time_s - (self.t0 if self.t0 is not None else vehicle_time_s)
        x, v = 1.0 + self.speed * t, self.speed
        if self.speed_up is not None and t > self.speed_up[0]:
            v = self.speed_up[1]
            x = 1.0 + self.speed * self.speed_up[0] + v * (t - self.speed_up[0])
        return (x, 0.4), (v, 0.0)

    def sample(self, vehicle_time_s, now_mono_s):
        self.t0 = vehicle_time_s if self.t0 is None else self.t0
        if vehicle_time_s - self.t0 > self.lost_after_s:
            return None
        (x, y), (v, _) = self.at(vehicle_time_s)
        return TargetSample((x, y, 0.0), (v, 0.0, 0.0))


def land(pad: Pad, vehicle: FakeVehicle | None = None, **kw) -> tuple[Flight, FakeVehicle]:
    v = vehicle or FakeVehicle("ardupilot")
    v.deck = pad.at  # it carries what lands on it, as ArduPilot's ship does
    cfg = config(**{"end_action": "land-on-target", "takeoff_alt_m": 1.5, "duration_s": 15.0, "law_name": "preview",
                    **kw})
    return fly(Flight(cfg, AbovePad(pad, cfg.landing.approach_m)), v, speedup=10), v


def disarms(vehicle) -> list[tuple[float, ...]]:
    return [a.params for _, a in vehicle.sent
            if isinstance(a, SendCommand) and a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and a.params[0] == 0]


def test_that_the_vehicle_touches_down_on_the_moving_pad_and_apf_gcs_disarms_it():
    f, v = land(Pad(0.5))
    assert f.outcome.exit_code == 0 and f.outcome.reason == "landed on the target", f.outcome
    assert not v.armed and v.pos[2] == 0.0
    (x, y), _ = f.pad.at(v.t)
    assert math.hypot(v.pos[0] - x, v.pos[1] - y) < 0.3  # on the deck, riding it
    assert disarms(v) and disarms(v)[0][1] == FORCE_DISARM  # ours, forced: no land detector needed
    s = f.landing.summary()
    assert s["result"] == "landed" and s["attempts"] == 1 and not s["aborts"] and s["disarmed"]
    assert -0.5 <= s["touchdown"]["vertical_speed_m_s"] < 0.0


def test_that_a_pad_that_stops_reporting_is_a_climb_and_a_hold_not_a_landing():
    f, v = land(Pad(0.5, lost_after_s=18.0))  # 3 s into the landing
    assert isinstance(f.outcome.error, LandingAborted) and f.outcome.exit_code == 10, f.outcome
    assert f.outcome.reason == "landing aborted: the pad stopped reporting"
    assert v.armed and v.mode == v.profile.mode_number("BRAKE") and v.pos[2] > 1.0  # held up there
    assert not disarms(v)


def test_that_a_pad_that_speeds_up_in_the_descent_is_an_abort_a_climb_and_a_landing_on_the_retry():
    # 0.5 m/s, then 3 m/s from 2 s into the landing: the vehicle falls behind, the gate is lost, it climbs
    # back to the approach height, catches up there, and lands on the second attempt (attitude output: velocity
    # output is held to 1 m/s by eqs. 17-18)
    f, v = land(Pad(0.5, speed_up=(17.0, 3.0)), output="attitude", airframe="multirotor", set_failsafe_params=True)
    s = f.landing.summary()
    assert f.outcome.exit_code == 0 and f.outcome.reason == "landed on the target", (f.outcome, s)
    assert s["attempts"] == 2 and len(s["aborts"]) == 1 and "the gate was lost" in s["aborts"][0]["why"], s
    assert not v.armed


def test_that_a_pad_that_outruns_the_vehicle_aborts_and_then_holds():
    # 3 m/s from 2 s into the landing, and the paper law's velocity output (1 m/s at most): the gate is lost,
    # the vehicle climbs back, and no gate comes at the approach height (the watchdog off: the landing's verdict)
    f, v = land(Pad(0.5, speed_up=(17.0, 3.0)), law_name="paper", watchdog=None,
                landing=LandingParams(approach_timeout_s=10.0))
    assert isinstance(f.outcome.error, LandingAborted) and f.outcome.exit_code == 10, f.outcome
    s = f.landing.summary()
    assert s["aborts"] and "the gate was lost" in s["aborts"][0]["why"], s
    assert "no gate at the approach height" in f.outcome.reason
    assert v.armed and v.pos[2] > 1.0 and not disarms(v) and v.mode == v.profile.mode_number("BRAKE")


def test_that_a_low_battery_in_the_track_lands_on_the_pad_not_where_the_vehicle_is():
    v = FakeVehicle("ardupilot")
    v.battery_drain_pct_s = 3.0  # 15 % left after ~28 s armed: inside the 15 s track
    f, v = land(Pad(0.5), v, duration_s=60.0)
    assert f.outcome.exit_code == 0 and f.outcome.reason == "landed on the target", f.outcome
    assert f.stats["battery_land"] == 1 and not v.armed
    assert not [a for _, a in v.sent if isinstance(a, SendCommand) and a.name == "DO_SET_MODE(LAND)"]
