"""The flight state machine in-process, on a virtual clock, against a scripted
ArduPilot or PX4 (tests/fakevehicle.py): every phase, failsafe and end reason,
in milliseconds of real time."""

import math

import pytest

from apf_gcs.mavlink.autopilots import ARDUPILOT, PX4
from apf_gcs.core.errors import (CommandRejected, ConfigError, LinkTimeout, PilotTookOver, TakeoffFailed, TargetLost,
                                 VehicleNotReady)
from apf_gcs.flight.machine import Flight, Phase, Say, SendCommand, SendHeartbeat, SendVelocity
from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.fakevehicle import FAILED, LOST, FakeVehicle, StillTarget, config, fly


def commands(vehicle, name=None):
    return [(t, a) for t, a in vehicle.sent if isinstance(a, SendCommand) and (name is None or a.name.startswith(name))]


def first_time(vehicle, name):
    return next(t for t, a in commands(vehicle, name))


def test_that_an_ardupilot_flight_runs_every_phase_in_order():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.reason == "mission complete" and f.outcome.exit_code == 0
    names = [a.name for _, a in commands(v)]
    order = [names.index(n) for n in ("DO_SET_MODE(GUIDED)", "ARM", "NAV_TAKEOFF", "DO_SET_MODE(BRAKE)")]
    assert order == sorted(order)
    # the mode is asked for only once the vehicle is ready: booted, pre-arm set, positions flowing
    assert first_time(v, "DO_SET_MODE") >= v.boot_s + v.ekf_s
    assert f.stats["setpoints"] == pytest.approx(20 * 20, abs=2)
    assert v.mode == ARDUPILOT.mode_number("BRAKE") and v.armed
    assert math.dist(v.pos, (1.0, 0.4, 1.2)) < 0.1  # it went to the (asymmetric) target, in ENU


def test_that_the_gcs_heartbeat_runs_at_1_hz_of_vehicle_time_at_any_speedup():
    for speedup, wall_step_s in ((1.0, 0.01), (20.0, 0.005)):
        v = FakeVehicle("ardupilot")
        fly(Flight(config(speedup=speedup), StillTarget()), v, speedup=speedup, wall_step_s=wall_step_s)
        gaps = [b - a for a, b in zip(v.heartbeats_heard, v.heartbeats_heard[1:], strict=False)]
        assert max(gaps) < 1.3 and sum(gaps) / len(gaps) == pytest.approx(1.0, abs=0.1), speedup


def test_that_a_mode_acked_but_not_shown_is_asked_again_and_never_armed_in():
    v = FakeVehicle("ardupilot")
    v.mode_sticks = False  # ACKs DO_SET_MODE, stays in STABILIZE
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, CommandRejected) and f.outcome.exit_code == 4
    assert "not shown in the HEARTBEAT" in str(f.outcome.error)
    assert len(commands(v, "DO_SET_MODE(GUIDED)")) >= 3
    assert commands(v, "ARM") == []


def test_that_a_mode_reverted_after_confirmation_is_a_takeover_before_arming():
    v = FakeVehicle("ardupilot")

    def revert(vehicle, a):  # the first ARM meets a vehicle that went back to STABILIZE
        if a.name == "ARM":
            vehicle.mode = 0
            return FAILED
        return None

    v.on_command = revert
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, PilotTookOver) and f.outcome.exit_code == 5
    assert "left GUIDED for STABILIZE" in str(f.outcome.error)
    assert not v.armed
    t_revert = first_time(v, "ARM")
    assert not [a for t, a in v.sent if t > t_revert + 0.2 and not isinstance(a, SendHeartbeat)]


def test_that_need_position_estimate_is_retried_until_the_ekf_is_ready():
    v = FakeVehicle("ardupilot", ekf_s=8.0)
    ekf_at = v.boot_s + v.ekf_s

    def early_position(vehicle, a):  # positions flow before arming works, as on ArduCopter
        return None

    v.ekf_s = 3.0  # LOCAL_POSITION_NED from 5 s...
    real = v.command

    def command(a):
        if a.name == "ARM" and v.t < ekf_at:  # ...but arming refused until 10 s
            v.statustext.append("Arm: Need Position Estimate")
            return FAILED
        return real(a)

    v.command = command
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    assert f.stats["arm_retries"] >= 1 and len(commands(v, "ARM")) >= 2
    assert first_time(v, "NAV_TAKEOFF") >= ekf_at


def test_that_a_permanent_arm_refusal_is_exit_4_with_the_vehicles_words():
    v = FakeVehicle("ardupilot")

    def refuse(vehicle, a):
        if a.name == "ARM":
            vehicle.statustext.append("PreArm: Throttle below failsafe")
            return FAILED
        return None

    v.on_command = refuse
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, CommandRejected) and f.outcome.exit_code == 4
    assert str(f.outcome.error) == "vehicle refused ARM: MAV_RESULT_FAILED (PreArm: Throttle below failsafe)"
    assert f.outcome.reason == "refused: ARM MAV_RESULT_FAILED"


@pytest.mark.parametrize("signed", [False, True], ids=["without a key", "with its key"])
def test_that_a_signing_vehicle_that_ignores_unsigned_commands_is_said_at_once_to_need_the_key(signed):
    v = FakeVehicle("ardupilot")
    v.signs_frames = True
    v.on_command = lambda vehicle, a: None if signed else LOST  # with the key it obeys; without, it ignores us
    f = fly(Flight(config(signed=signed), StillTarget()), v, speedup=10)
    if signed:
        assert f.outcome.exit_code == 0, f.outcome
        return
    assert isinstance(f.outcome.error, VehicleNotReady) and f.outcome.exit_code == 4
    assert str(f.outcome.error) == ("the vehicle signs its MAVLink (MAVLink 2 signing) and answered no unsigned "
                                    "command (SET_MESSAGE_INTERVAL(LOCAL_POSITION_NED)): give its key with "
                                    "--signing-key")
    assert len(commands(v, "SET_MESSAGE_INTERVAL")) == 3  # the first request's three sends, then no more


def test_that_an_unanswered_request_of_a_vehicle_that_does_not_sign_is_a_warning():
    v = FakeVehicle("ardupilot")
    v.on_command = lambda vehicle, a: LOST if a.name.startswith("SET_MESSAGE_INTERVAL") else None
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.stats["optional_requests_failed"] == 6, f.outcome


def test_that_a_refused_optional_request_is_a_warning_and_the_flight_goes_on():
    v = FakeVehicle("ardupilot")
    v.on_command = lambda vehicle, a: FAILED if a.name == "SET_MESSAGE_INTERVAL(HEARTBEAT)" else None
    f = Flight(config(), StillTarget())
    said = []
    v_act = v.act
    v.act = lambda a: (said.append(a.text) if isinstance(a, Say) else None) or v_act(a)
    fly(f, v, speedup=10)
    assert f.outcome.exit_code == 0
    assert "warning: SET_MESSAGE_INTERVAL(HEARTBEAT): MAV_RESULT_FAILED; going on" in said


def test_that_a_vehicle_never_ready_is_exit_4_naming_what_is_missing():
    v = FakeVehicle("ardupilot", prearm_s=1e9)
    f = fly(Flight(config(ready_timeout_s=30.0), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, VehicleNotReady) and f.outcome.exit_code == 4
    assert "the pre-arm checks (SYS_STATUS)" in str(f.outcome.error)
    assert commands(v, "DO_SET_MODE") == []


def test_that_no_heartbeat_is_exit_3():
    v = FakeVehicle("ardupilot", sysid=7)  # nobody is system 1
    f = fly(Flight(config(heartbeat_timeout_s=2.0), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, LinkTimeout) and f.outcome.reason == "no vehicle"


def test_that_another_autopilot_is_a_one_line_config_error():
    v = FakeVehicle("ardupilot")
    v.profile = type(ARDUPILOT)(**{**ARDUPILOT.__dict__, "autopilot_id": mavlink.MAV_AUTOPILOT_GENERIC})
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, ConfigError) and "MAV_AUTOPILOT_GENERIC" in str(f.outcome.error)


def test_that_other_components_heartbeats_are_not_the_vehicles():
    v = FakeVehicle("ardupilot")
    v.gimbal_heartbeats = True  # a gimbal (154) and a stranger component (42) in STABILIZE
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0
    assert f.stats["ignored_heartbeats"] > 20


def test_that_target_compid_names_the_autopilot_when_another_component_speaks_first():
    import apf_gcs.mavlink.telemetry as tm

    stranger = tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, ARDUPILOT.autopilot_id, 0, False, mavlink.MAV_STATE_STANDBY)
    outcomes = {}
    for compid in (None, 1):
        f = Flight(config(vehicle_compid=compid), StillTarget())
        f.start(999.0)
        f.handle(stranger, 1, 42, 999.0)  # a companion claiming to be the autopilot, before it speaks
        outcomes[compid] = (fly(f, FakeVehicle("ardupilot"), speedup=10).outcome.exit_code, f.v.compid)
    assert outcomes[1] == (0, 1)  # --target-compid 1: the stranger was never the vehicle
    assert outcomes[None][1] == 42 and outcomes[None][0] != 0  # without it, the first one is taken


def test_that_a_px4_flight_streams_before_offboard_and_climbs_on_setpoints():
    v = FakeVehicle("px4")
    f = fly(Flight(config(takeoff_alt_m=3.0), StillTarget((0.5, 0.5, 3.0))), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    t_mode = first_time(v, "DO_SET_MODE(OFFBOARD)")
    before = [t for t, a in v.sent if isinstance(a, SendVelocity) and t < t_mode]
    assert len(before) >= 15 and t_mode - before[0] >= 0.9  # a second of setpoints first
    assert commands(v, "NAV_TAKEOFF") == []
    assert first_time(v, "ARM") > t_mode
    assert f.stats["climb_setpoints"] > 10
    assert v.mode == PX4.mode_number("LOITER")
    # never more than 0.5 s of vehicle time between setpoints while in OFFBOARD
    sp = [t for t, a in v.sent if isinstance(a, SendVelocity) and t_mode <= t]
    assert max(b - a for a, b in zip(sp, sp[1:], strict=False)) <= 0.5


def test_that_px4s_offboard_failsafe_is_a_takeover():
    v = FakeVehicle("px4")

    def stall(flight, vehicle):  # the stream stops mid-track: a stalled controller
        if flight.phase is Phase.TRACKING and flight.stats["setpoints"] >= 50:
            vehicle.act = lambda a: vehicle.sent.append((vehicle.t, a))
        return False

    f = fly(Flight(config(takeoff_alt_m=3.0), StillTarget((0.5, 0.5, 3.0))), v, speedup=10, until=stall)
    assert isinstance(f.outcome.error, PilotTookOver) and f.outcome.exit_code == 5
    assert "left OFFBOARD for POSCTL (its failsafe: MAV_STATE_CRITICAL)" in str(f.outcome.error)


@pytest.mark.parametrize("loss", [0.2, 0.4])
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_that_ten_of_ten_flights_start_and_finish_on_a_lossy_link(autopilot, loss):
    # every command, ACK, HEARTBEAT, position and setpoint is lost with this probability (the bar
    # is 0.2; at 0.4 six sends per command were not always enough): the setup's commands are
    # retried with backoff until the readiness deadline, so none fails
    outcomes, resends = [], 0
    for seed in range(10):
        v = FakeVehicle(autopilot)
        f = fly(Flight(config(takeoff_alt_m=2.0), StillTarget((1.0, 0.4, 2.0))), v, speedup=10, loss=loss, seed=seed)
        outcomes.append((f.outcome.reason, f.outcome.exit_code))
        resends += sum(1 for _, a in commands(v) if a.confirmation > 0)
    assert outcomes == [("mission complete", 0)] * 10
    assert resends > 0  # the loss was real: commands were sent again


def takeoffs_lost(n):
    """An on_command hook: the first ``n`` NAV_TAKEOFFs never arrive (a lossy link's run of bad luck)."""
    lost = []

    def hook(vehicle, a):
        if a.command == mavlink.MAV_CMD_NAV_TAKEOFF and len(lost) < n:
            lost.append(vehicle.t)
            return LOST
        return None
    return hook, lost


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_that_an_auto_disarm_on_the_ground_before_the_take_off_is_armed_again(autopilot):
    # ArduCopter's DISARM_DELAY (PX4's COM_DISARM_PRFLT) is 10 s: the resend after a lost NAV_TAKEOFF
    # comes 7 s of vehicle time later at speed-up 10, so two lost ones outlast it (CI saw that on the
    # 20 %-loss loopback flight). The vehicle sat disarmed on the ground: arming again is safe.
    v = FakeVehicle(autopilot)
    v.disarm_delay_s = 10.0
    v.on_command, lost = takeoffs_lost(2)
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.reason == "mission complete" and f.outcome.exit_code == 0, f.outcome
    arms = [t for t, a in commands(v, "ARM") if a.params[0] == 1]
    if autopilot == "ardupilot":
        assert len(lost) == 2 and f.stats["rearms_after_auto_disarm"] == 1
        assert len(arms) == 2 and arms[1] > lost[1]
        assert [a.text for _, a in v.sent if isinstance(a, Say) and "disarmed itself" in a.text] == [
            "warning: the vehicle disarmed itself on the ground before its take-off; arming again"]
    else:  # PX4 takes off on setpoints, at once: nothing to lose, no idle time on the ground
        assert lost == [] and f.stats["rearms_after_auto_disarm"] == 0 and len(arms) == 1


def test_that_a_take_off_that_never_gets_through_is_a_failed_take_off_on_a_disarmed_vehicle():
    v = FakeVehicle("ardupilot")
    v.disarm_delay_s = 10.0
    v.on_command, lost = takeoffs_lost(1000)
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, TakeoffFailed) and f.outcome.exit_code == 4, f.outcome
    assert "disarmed itself on the ground 3 times" in str(f.outcome.error)
    assert f.stats["rearms_after_auto_disarm"] == 2 and not v.armed and v.pos[2] == 0.0
    assert len([a for _, a in commands(v, "ARM") if a.params[0] == 1]) == 3


def test_that_a_disarm_in_the_climb_is_still_a_takeover():
    v = FakeVehicle("ardupilot")

    def disarm_in_the_climb(flight, vehicle):  # a pilot's kill switch, half-way up; never ends the run itself
        if vehicle.climbing_to is not None and vehicle.pos[2] > 0.5 and vehicle.armed:
            vehicle.armed = False
        return False

    f = fly(Flight(config(takeoff_alt_m=2.0), StillTarget((0.5, 0.5, 2.0))), v, speedup=10,
            until=disarm_in_the_climb)
    assert isinstance(f.outcome.error, PilotTookOver) and "was disarmed" in str(f.outcome.error), f.outcome
    assert f.stats["rearms_after_auto_disarm"] == 0


def stall_once(wall_s, after_setpoints=50):
    """A stall of the controller's own process, once, mid-track (SIGSTOP, a swap storm)."""
    done = []

    def stall(flight, vehicle):
        if not done and flight.phase is Phase.TRACKING and flight.stats["setpoints"] >= after_setpoints:
            done.append(True)
            return wall_s
        return 0.0
    return stall


def test_that_after_a_stall_of_its_own_the_backlog_is_read_before_any_verdict():
    # PX4's failsafe fires during the stall's 30 s of vehicle time, and the backlog shows it in
    # order: the verdict is that takeover (exit 5), not a stale ATTITUDE (exit 3)
    v = FakeVehicle("px4")
    f = fly(Flight(config(takeoff_alt_m=3.0, duration_s=60.0), StillTarget((0.5, 0.5, 3.0))), v, speedup=10,
            stall=stall_once(3.0))
    assert isinstance(f.outcome.error, PilotTookOver) and f.outcome.exit_code == 5, f.outcome
    assert "(its failsafe: MAV_STATE_CRITICAL)" in str(f.outcome.error)
    # ArduPilot's GUIDED has no such failsafe: the flight goes on to the end, and the yaw, read from
    # the backlog just after each position, was never taken for stale; but 10 s on one setpoint is past
    # GUID_TIMEOUT: the schedule slipped, and the end says so instead of "mission complete"
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(), StillTarget()), v, speedup=10, stall=stall_once(1.0))
    assert f.outcome.reason == "schedule slipped" and f.outcome.exit_code == 14, f.outcome
    assert f.tracking_time_s >= 20.0 and f.stats["stale_attitude_holds"] == 0


class Conducted(Flight):
    """Ended from outside once it has tracked 25 s, without an error, as a formation's conductor ends each
    vehicle when the formation is complete."""

    def tick(self, now: float) -> None:
        super().tick(now)
        if self.phase is Phase.TRACKING and self.tracking_time_s >= 25.0 and self.ending is None:
            self.finish("formation complete", None, now)


def test_that_a_formations_complete_is_no_success_for_a_vehicle_whose_schedule_slipped():
    # a formation beside two busy loops had ended "formation complete", exit 0, with 25 % of each vehicle's
    # periods late and 8-12 s on one setpoint (slot RMS 4-8 m): a success claimed from outside is judged too
    f = fly(Conducted(config(duration_s=60.0), StillTarget()), FakeVehicle("ardupilot"), speedup=10,
            stall=stall_once(1.0))
    assert f.outcome.reason == "schedule slipped" and f.outcome.exit_code == 14, f.outcome
    assert str(f.outcome.error).startswith("schedule slipped: the vehicle flew 10.0")
    f = fly(Conducted(config(duration_s=60.0), StillTarget()), FakeVehicle("ardupilot"), speedup=10)
    assert f.outcome.reason == "formation complete" and f.outcome.exit_code == 0, f.outcome
    assert 25.0 <= f.tracking_time_s < 26.0


def test_that_a_lost_link_in_flight_is_exit_3_and_asks_for_the_hold():
    v = FakeVehicle("ardupilot")

    def cut(flight, vehicle):
        if flight.phase is Phase.TRACKING and flight.stats["setpoints"] >= 40:
            vehicle.telemetry_on = False
        return False

    f = fly(Flight(config(), StillTarget()), v, speedup=10, until=cut)
    assert isinstance(f.outcome.error, LinkTimeout) and f.outcome.reason == "link lost"
    assert "LOCAL_POSITION_NED and ATTITUDE (link lost)" in str(f.outcome.error)
    assert commands(v, "DO_SET_MODE(BRAKE)")


def test_that_a_lost_target_holds_then_ends_with_exit_6():
    v = FakeVehicle("ardupilot")
    target = StillTarget()

    def lose(flight, vehicle):
        if flight.stats["setpoints"] >= 30:
            target.lost = True
        return False

    f = fly(Flight(config(duration_s=100.0, target_lost_end_s=5.0), target), v, speedup=10, until=lose)
    assert isinstance(f.outcome.error, TargetLost) and f.outcome.exit_code == 6
    assert f.outcome.reason == "target lost"
    assert f.stats["target_lost_ticks"] == pytest.approx(5 * 20, abs=3)  # 5 s of holds at 20 Hz


def test_that_ctrl_c_in_flight_holds_and_before_take_off_disarms():
    v = FakeVehicle("ardupilot")
    f = Flight(config(duration_s=100.0), StillTarget())

    def ctrl_c(flight, vehicle):
        if flight.stats["setpoints"] >= 10 and not flight.stop_requested:
            flight.request_stop()
        return False

    fly(f, v, speedup=10, until=ctrl_c)
    assert f.outcome.reason == "interrupted" and f.outcome.exit_code == 130
    assert v.mode == ARDUPILOT.mode_number("BRAKE") and v.pos[2] > 0.5
    v2 = FakeVehicle("ardupilot")
    f2 = Flight(config(), StillTarget())
    v2.on_command = lambda vehicle, a: FAILED if a.name == "NAV_TAKEOFF" else None
    fly(f2, v2, speedup=10)
    assert f2.outcome.exit_code == 4 and not v2.armed and commands(v2, "DISARM")


def test_that_a_slow_climb_is_a_failed_take_off_not_a_lost_link():
    v = FakeVehicle("ardupilot")
    real = v.physics

    def sluggish(dt):  # climbs at 1 cm/s
        real(dt)
        if v.climbing_to is not None:
            v.pos[2] -= 0.99 * dt
    v.physics = sluggish
    f = fly(Flight(config(), StillTarget()), v, speedup=10)
    assert f.outcome.reason == "take-off failed" and f.outcome.exit_code == 4
    assert "did not climb to 1 m" in str(f.outcome.error)
    assert commands(v, "DO_SET_MODE(BRAKE)")  # airborne: it is left holding


def test_that_land_waits_for_the_disarm():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(end_action="land"), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0 and not v.armed and v.pos[2] == 0.0
    assert commands(v, "DO_SET_MODE(LAND)")


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_that_end_rtl_hands_the_vehicle_to_the_autopilots_return_to_launch(kind):
    v = FakeVehicle(kind)
    f = fly(Flight(config(end_action="rtl"), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.outcome.reason == "mission complete", f.outcome
    assert v.armed and v.mode == v.profile.mode_number(v.profile.rtl_mode)


@pytest.mark.parametrize("fault", ["nan", "time_jump"])
def test_that_bad_positions_are_rejected_counted_and_end_as_a_lost_link(fault):
    v = FakeVehicle("ardupilot")

    def spoil(flight, vehicle):
        if flight.stats["setpoints"] >= 40:
            if fault == "nan":
                vehicle.positions_nan = True
            else:
                vehicle.time_jump_s = 1000.0
        return False

    f = fly(Flight(config(duration_s=100.0), StillTarget()), v, speedup=10, until=spoil)
    assert f.outcome.reason == "link lost" and f.outcome.exit_code == 3  # never "mission complete"
    key = "rejected_position_non_finite" if fault == "nan" else "rejected_position_time_jump"
    assert f.stats[key] > 10
    sent = [a.velocity_ned_m_s for _, a in v.sent if isinstance(a, SendVelocity)]
    assert all(math.isfinite(x) for s in sent for x in s)


def test_that_the_status_line_shows_phase_mode_altitude_and_the_vehicles_words():
    from apf_gcs.flight.session import Session

    v = FakeVehicle("ardupilot", prearm_s=3.0)
    f = Flight(config(), StillTarget())
    lines = []
    s = Session(None, config(), StillTarget())
    s.flight = f

    def watch(flight, vehicle):
        lines.append(s.status_text())
        if flight.phase is Phase.TRACKING and vehicle.t > 30 and not vehicle.statustext:
            vehicle.statustext.append("EKF3 lane switch 1")
        return False

    fly(f, v, speedup=10, until=watch)
    assert any("waiting for the pre-arm checks (SYS_STATUS)" in ln for ln in lines)
    assert any("waiting for a position estimate (LOCAL_POSITION_NED)" in ln for ln in lines)
    assert any(ln.startswith("GUIDED    ARMED") and "tracking " in ln and "/20 s" in ln for ln in lines)
    assert any("alt  1.00 m" in ln for ln in lines)
    assert any(ln.endswith("| EKF3 lane switch 1") for ln in lines)
    assert s.status_text().startswith("BRAKE")  # the mode in force, to the end


def test_that_an_arm_acked_but_not_shown_is_asked_again_and_three_unshown_end_the_flight():
    from apf_gcs.mavlink.dialect import mavlink

    arm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM

    def ignoring_arms(v, times):
        real = v.command

        def command(a):
            if a.command == arm and a.params[0] == 1 and v.ignored < times:
                v.ignored += 1
                return mavlink.MAV_RESULT_ACCEPTED  # ACKed, and nothing happens (a vehicle that changed its mind)
            return real(a)

        v.ignored, v.command = 0, command
        return v

    v = ignoring_arms(FakeVehicle("ardupilot"), 1)
    f = fly(Flight(config(takeoff_alt_m=1.0), StillTarget((0.5, 0.5, 1.0))), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.stats["arm_requests_repeated"] == 1
    v = ignoring_arms(FakeVehicle("ardupilot"), 10)
    f = fly(Flight(config(takeoff_alt_m=1.0), StillTarget((0.5, 0.5, 1.0))), v, speedup=10)
    assert isinstance(f.outcome.error, LinkTimeout) and "report armed" in str(f.outcome.error)
    assert v.ignored == 3 and not v.armed
