"""The speed limit and the schedule in flight: against the scripted ArduPilot and PX4 on a virtual clock."""

from __future__ import annotations

import math
import re

import pytest

from apf_gcs.core.fence import Fence
from apf_gcs.core.errors import EstimateJumped, ScheduleSlipped, VehicleNotReady
from apf_gcs.core.limits import SpeedLimits
from apf_gcs.core.shapes import cylinder
from apf_gcs.flight.machine import Flight, Phase, Say, SendAttitude, SendCommand, SendVelocity
from apf_gcs.flight.stream import ARDRONE_LIMITS, FALLBACK_LIMITS, speed_limits
from apf_gcs.mavlink.autopilots import ARDUPILOT, PX4
from apf_gcs.testing.fakevehicle import FakeVehicle, MovingTarget, StillTarget, config, fly
from apf_gcs.flight.targets import TargetSample


def velocity_setpoints(v: FakeVehicle) -> list[tuple[float, tuple[float, float, float]]]:
    return [(t, a.velocity_ned_m_s) for t, a in v.sent if isinstance(a, SendVelocity)]


def test_that_no_velocity_setpoint_is_faster_than_max_speed_and_the_summary_says_it_bit():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(max_speed_m_s=1.5, law_name="preview", law=config().law.__class__(vcr_limit_m_s=5.0)),
                   MovingTarget(3.0)), v, speedup=10)
    speeds = [math.hypot(n, e) for _, (n, e, _) in velocity_setpoints(v)]
    assert max(speeds) <= 1.5 + 1e-9 and max(speeds) > 1.49  # it bit, and held the limit
    s = f.stream.limiter.summary()
    assert s["max_speed_m_s"] == 1.5 and s["speed_limited"] > 100
    assert f.outcome.exit_code in (0, 8)  # (a 3 m/s target flown at 1.5 falls behind: the watchdog may end it)


def test_that_a_target_that_starts_at_3_m_s_is_fed_forward_on_a_ramp_not_a_step():
    def first_second(max_accel):
        v = FakeVehicle("ardupilot")
        law = config().law.__class__(vcr_limit_m_s=10.0)
        f = fly(Flight(config(max_accel_m_s2=max_accel, law=law, duration_s=5.0), MovingTarget(3.0)), v, speedup=10)
        t0 = f.track_t0_ms / 1000.0
        return [e for t, (n, e, d) in velocity_setpoints(v) if t0 <= t < t0 + 1.0], f.stream.limiter

    ramped, limiter = first_second(1.0)
    stepped, _ = first_second(1000.0)
    # the gradient's pull toward the target 1 m east and 0.4 m north is 2 m/s east at once, in both; V_T's
    # 3 m/s comes at once only without the ramp, and at 1 m/s^2 (0.05 m/s a period) with it
    assert stepped[0] > 4.5 and ramped[0] < 2.2
    assert all(b - a < 0.3 for a, b in zip(ramped, ramped[1:], strict=False))
    assert limiter.accel_limited >= 19 and limiter.limits.accel_m_s2 == 1.0


@pytest.mark.parametrize("kind, params, limits, named", [
    ("ardupilot", {"LOIT_SPEED": 120.0, "WPNAV_SPEED_UP": 100.0, "WPNAV_SPEED_DN": 50.0, "WPNAV_ACCEL": 150.0},
     SpeedLimits(1.2, 1.0, 0.5, 1.5), "LOIT_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN, WPNAV_ACCEL"),
    ("px4", {"MPC_XY_VEL_MAX": 4.0, "MPC_Z_VEL_MAX_UP": 2.0, "MPC_Z_VEL_MAX_DN": 1.0, "MPC_ACC_HOR": 3.0},
     SpeedLimits(4.0, 2.0, 1.0, 3.0), "MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN, MPC_ACC_HOR"),
])
def test_that_the_default_limits_are_the_autopilots_own_as_read_at_start(kind, params, limits, named):
    v = FakeVehicle(kind)
    v.params.update(params)
    f = fly(Flight(config(takeoff_alt_m=2.0), StillTarget((1.0, 0.4, 2.0))), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    assert f.stream.limiter.limits == limits
    assert f.stream.limits_source == f"the autopilot's {named}"


def test_that_unread_limits_are_a_cautious_default_indoors_tighter_and_a_flag_wins():
    assert speed_limits(config(), ARDUPILOT, {}) == (FALLBACK_LIMITS, "a cautious default (the autopilot's unread)")
    assert speed_limits(config(bundled_sim=True), ARDUPILOT, {})[0] == ARDRONE_LIMITS
    indoor, why = speed_limits(config(indoor=True), PX4, {"MPC_XY_VEL_MAX": 12.0, "NAN": math.nan})
    assert indoor.horizontal_m_s == 2.0 and "indoor" in why
    given, why = speed_limits(config(indoor=True, max_speed_m_s=3.0, max_vertical_m_s=0.4), PX4,
                              {"MPC_Z_VEL_MAX_UP": -1.0})  # a bad value read is not a limit
    assert (given.horizontal_m_s, given.up_m_s, given.down_m_s) == (3.0, 0.4, 0.4) and "as given" in why


def world_accel(q_wxyz) -> tuple[float, float]:
    """The east and north acceleration an attitude setpoint stands for on a drag-free multirotor (written out
    here from the quaternion, as the fake vehicle does: an independent check of the frames)."""
    w, x, y, z = q_wxyz
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw_ned = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    forward, right = -9.80665 * math.tan(pitch), 9.80665 * math.tan(roll)
    east = forward * math.sin(yaw_ned) + right * math.cos(yaw_ned)
    return east, forward * math.cos(yaw_ned) - right * math.sin(yaw_ned)


def stall_after(wall_s: float, after_setpoints: int = 100):
    done: list[bool] = []

    def stall(flight, vehicle):
        if not done and flight.phase is Phase.TRACKING and flight.stats["setpoints"] >= after_setpoints:
            done.append(True)
            vehicle.stall_ended_t = vehicle.t + wall_s * 10.0  # speed-up 10
            return wall_s
        return 0.0
    return stall


def test_that_the_first_attitude_sent_after_a_stall_brakes_against_the_measured_velocity():
    # attitude output on a drag-free multirotor: the last tilt accelerates it for the whole stall (2 s
    # of vehicle time, inside GUID_TIMEOUT's 3 s, flown with --failsafe-timeout 3); what comes after the stall
    # must stop it, not resume
    v = FakeVehicle("ardupilot")
    v.params["GUID_TIMEOUT"] = 3.0
    v.stall_ended_t = math.inf
    f = fly(Flight(config(output="attitude", law_name="preview", duration_s=40.0, failsafe_timeout_s=3.0),
                   MovingTarget(1.0)), v,
            speedup=10, stall=stall_after(0.2))
    first = next(a for t, a in v.sent if isinstance(a, SendAttitude) and t >= v.stall_ended_t - 1e-9)
    a_e, a_n = world_accel(first.q_wxyz)
    assert a_e < -2.0 and abs(a_n) < 0.5  # it flew east at about 1 m/s: the first setpoint stops that
    sched = f.schedule.summary(3.0)
    assert sched["stalls"] == 1 and sched["stall_brakes"] >= 2 and 1.9 <= sched["longest_stall_s"] <= 2.2
    assert 0.0 <= sched["longest_stall_cpu_s"] < 0.1, sched  # the loop slept through it: none of it was its work
    assert 1.9 <= sched["longest_gap_s"] < 3.0 and f.outcome.exit_code == 0, f.outcome  # within the bound


def test_that_a_gap_as_long_as_the_autopilots_timeout_ends_schedule_slipped_not_mission_complete():
    v = FakeVehicle("ardupilot")
    v.params["GUID_TIMEOUT"] = 3.0
    v.stall_ended_t = math.inf
    f = fly(Flight(config(duration_s=40.0), StillTarget()), v, speedup=10, stall=stall_after(0.5))
    assert isinstance(f.outcome.error, ScheduleSlipped) and f.outcome.exit_code == 14, f.outcome
    assert f.outcome.reason == "schedule slipped"
    assert str(f.outcome.error).startswith("schedule slipped: the vehicle flew 5.0")
    assert "(bound 3 s, the autopilot's setpoint timeout)" in str(f.outcome.error)
    assert v.armed and v.mode == v.profile.mode_number("BRAKE")  # and then held, as any end


def test_that_a_starved_run_says_how_late_it_was_and_is_no_measurement():
    v = FakeVehicle("px4")

    def starved(flight, vehicle):  # 100 ms of every 110 ms of wall time lost: each read is a backlog of 4
        return 0.1 if flight.phase is Phase.TRACKING else 0.0

    f = fly(Flight(config(takeoff_alt_m=2.0, speedup=2.0), StillTarget((1.0, 0.4, 2.0))), v, speedup=2,
            stall=starved)
    assert isinstance(f.outcome.error, ScheduleSlipped) and f.outcome.exit_code == 14, f.outcome
    sched = f.schedule.summary(None)
    assert sched["late_fraction"] > 0.2 and sched["periods"] > 100
    assert f"{sched['late_periods']} of {sched['periods']} control periods late" in str(f.outcome.error)


def test_that_a_run_answering_slowly_for_a_stretch_is_no_measurement_though_no_period_was_late():
    # every position answered, none dropped, but for 6 s of the track each setpoint went out 30 ms of wall time
    # (0.3 s of the vehicle's at speed-up 10: six periods) after its position came: the machine was loaded
    v = FakeVehicle("ardupilot")

    def loaded(flight) -> float:
        t = flight.tracking_time_s
        return 0.030 if t is not None and 5.0 <= t < 11.0 else 0.0005

    f = fly(Flight(config(duration_s=20.0), MovingTarget(1.0)), v, speedup=10, answer=loaded)
    assert isinstance(f.outcome.error, ScheduleSlipped) and f.outcome.exit_code == 14, f.outcome
    sched = f.schedule.summary(None)
    assert sched["late_periods"] == 0 and sched["longest_gap_s"] < 0.075, sched
    assert sched["worst_slow_fraction"] == 1.0 and sched["slowest_answer_s"] == pytest.approx(0.3), sched
    assert 0.2 < sched["slow_answers"] / sched["answers"] < 0.4, sched
    assert "in its worst 5 s, 100 of 100 setpoints went out more than one control period" in str(f.outcome.error)
    quiet = fly(Flight(config(duration_s=20.0), MovingTarget(1.0)), FakeVehicle("ardupilot"), speedup=10,
                answer=lambda flight: 0.0005)  # the same flight answered in half a millisecond: sound
    assert quiet.outcome.exit_code == 0 and quiet.schedule.slow == 0, quiet.outcome


@pytest.mark.parametrize("kind, name, default", [("ardupilot", "GUID_TIMEOUT", 3.0), ("px4", "COM_OF_LOSS_T", 1.0)])
def test_that_attitude_output_is_refused_on_a_slow_setpoint_timeout_naming_it_and_its_value(kind, name, default):
    v = FakeVehicle(kind)
    f = fly(Flight(config(output="attitude", speedup=1.0, takeoff_alt_m=2.0), StillTarget()), v, speedup=1)
    assert isinstance(f.outcome.error, VehicleNotReady) and f.outcome.exit_code == 4, f.outcome
    assert str(f.outcome.error) == (f"attitude output needs {name} at most 0.5 s, so that a stalled setpoint stream "
                                    f"leaves the vehicle tilted no longer; it is {default:g} s: set it, or give "
                                    "--set-failsafe-params (or fly --output velocity)")
    assert not v.armed and v.params[name] == default  # nothing was changed, nothing armed


@pytest.mark.parametrize("kind, name", [("ardupilot", "GUID_TIMEOUT"), ("px4", "COM_OF_LOSS_T")])
def test_that_set_failsafe_params_sets_the_timeout_to_the_bound_and_flies(kind, name):
    v = FakeVehicle(kind)
    f = fly(Flight(config(output="attitude", speedup=1.0, takeoff_alt_m=2.0, duration_s=5.0,
                          set_failsafe_params=True), StillTarget((1.0, 0.4, 2.0))), v, speedup=1)
    assert f.outcome.exit_code == 0, f.outcome
    assert v.params[name] == 0.5
    assert f"{name} set to 0.5 s (it was more than 0.5 s)" in [a.text for _, a in v.sent if isinstance(a, Say)]


def test_that_a_timeout_that_cannot_be_read_is_no_attitude_output():
    v = FakeVehicle("ardupilot")
    v.params.clear()  # it answers no PARAM_REQUEST_READ for it
    f = fly(Flight(config(output="attitude"), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, VehicleNotReady) and "could not read GUID_TIMEOUT" in str(f.outcome.error)


@pytest.mark.parametrize("kind, name, kept", [("ardupilot", "GUID_TIMEOUT", False), ("px4", "COM_OF_LOSS_T", True)])
def test_that_at_a_speed_up_a_levelling_timeout_is_bound_in_vehicle_time_and_a_failsafe_in_wall_time(kind, name,
                                                                                                     kept):
    # at 10x a wall second's stall is 10 vehicle seconds: ArduCopter's 3 s GUID_TIMEOUT would leave the vehicle
    # tilted 3 s (a busy suite's SITL flight reached 11.8 m/s so), so it is set to 0.5 s of vehicle time; PX4's
    # 1 s COM_OF_LOSS_T is a failsafe that ends the flight, bound by the wall (5 vehicle s at 10x), and kept
    v = FakeVehicle(kind)
    default = v.params[name]
    f = fly(Flight(config(output="attitude", speedup=10.0, takeoff_alt_m=2.0, duration_s=5.0,
                          set_failsafe_params=True), StillTarget((1.0, 0.4, 2.0))), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    assert v.params[name] == (default if kept else 0.5)


def test_that_velocity_output_needs_no_setpoint_timeout_bound():
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(speedup=1.0, duration_s=3.0), StillTarget()), v, speedup=1)  # velocity: GUID_TIMEOUT 3
    assert f.outcome.exit_code == 0 and v.params["GUID_TIMEOUT"] == 3.0, f.outcome


def test_that_a_jump_of_the_estimate_brakes_re_references_and_tracks_on():
    # a relay's 20 m offset of LOCAL_POSITION_NED mid-track: the vehicle never flies to the target 20 m off
    v = FakeVehicle("ardupilot")
    jump_at, where = [], []

    def offset(t, pos):
        if not jump_at and v.armed and v.pos[2] > 0.9 and t > 30.0:
            jump_at.append(t)
            where.append(tuple(v.pos))
        return (pos[0], pos[1] + 20.0, pos[2]) if jump_at else pos

    v.estimate_of = offset
    f = fly(Flight(config(duration_s=40.0), MovingTarget(0.3)), v, speedup=10)
    assert jump_at and f.outcome.exit_code == 0, f.outcome
    assert f.stats["estimate_jumps"] == 1 and f.stats["estimate_jump_brakes"] == 1
    assert f.v.frame_offset_enu_m == pytest.approx((0.0, 20.0, 0.0), abs=1e-6)
    assert abs(v.pos[1] - where[0][1]) < 1.0  # in the truth it never went north after the phantom
    assert "warning: the position estimate jumped 20.00 m (its frame re-referenced): braking for 2 s" in [
        a.text for _, a in v.sent if isinstance(a, Say)]


def test_that_an_estimate_that_keeps_jumping_ends_the_track_with_its_own_exit_code():
    v = FakeVehicle("ardupilot")
    v.estimate_of = lambda t, pos: (pos[0] + 5.0 * (int(t / 4.0) % 2) * (t > 25.0), pos[1], pos[2])  # 5 m, every 4 s
    f = fly(Flight(config(duration_s=60.0), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, EstimateJumped) and f.outcome.exit_code == 15, f.outcome
    assert str(f.outcome.error).startswith("estimate jumping: the position estimate jumped 5.00 m")
    assert v.mode == v.profile.mode_number("BRAKE")  # --fence-action hold


def px4_resetting(at_s: tuple[float, ...], step_m: float = 0.0) -> tuple[FakeVehicle, list]:
    """A PX4 whose estimator resets (its ODOMETRY reset_counter steps) at these vehicle times, its position
    estimate stepping ``step_m`` east at each, and where the vehicle truly was at each."""
    v, where = FakeVehicle("px4"), []

    def estimate(t, pos):
        while len(where) < len(at_s) and t >= at_s[len(where)]:
            where.append(tuple(v.pos))
            v.estimator_resets += 1
        return (pos[0] + step_m * len(where), pos[1], pos[2])

    v.estimate_of = estimate
    return v, where


def test_that_px4s_word_of_an_estimator_reset_brakes_once_tracking_and_is_only_counted_before():
    # EKF2 steps ODOMETRY's reset_counter at each reset of its position, velocity or attitude: the flight brakes
    # on it as on a jump it saw, while it tracks; in the take-off (PX4's yaw alignment, 15 s in) it only counts
    v, where = px4_resetting((12.0, 40.0))
    f = fly(Flight(config(duration_s=40.0), MovingTarget(0.3)), v, speedup=10)
    assert len(where) == 2 and f.outcome.exit_code == 0 and f.track_t0_ms > 12_000, (f.outcome, f.track_t0_ms)
    assert f.stats["estimator_resets"] == 2 and f.stats["estimate_jump_brakes"] == 1, f.stats
    said = [a.text for _, a in v.sent if isinstance(a, Say)]
    assert "warning: the autopilot reset its estimate (ODOMETRY reset_counter now 2): braking for 2 s" in said
    assert [t for t, a in v.sent if isinstance(a, SendCommand) and a.command == 511
            and a.params[0] == 331] != []  # SET_MESSAGE_INTERVAL(ODOMETRY) asked for


@pytest.mark.parametrize("step_m", [0.0, 1.5])
def test_that_px4s_estimator_resetting_three_times_in_30_s_ends_the_track_with_exit_15(step_m):
    v, _ = px4_resetting((40.0, 45.0, 50.0), step_m)
    f = fly(Flight(config(duration_s=60.0), StillTarget()), v, speedup=10)
    assert isinstance(f.outcome.error, EstimateJumped) and f.outcome.exit_code == 15, f.outcome
    assert re.match(r"estimate jumping: .*, the 3rd time in 10\.", str(f.outcome.error)), f.outcome.error
    if not step_m:
        assert "(ODOMETRY reset_counter now 3)" in str(f.outcome.error)


def test_that_px4s_word_of_a_reset_and_the_step_it_made_are_one_reset():
    # PX4 SIH, its vision regained after 2 s: reset_counter stepped, and its position 1.33 m, 36 ms apart; two
    # such resets, each said and seen, were counted as four and ended the track (exit 15) on the "3rd"
    v, where = px4_resetting((30.0, 40.0), step_m=1.5)
    f = fly(Flight(config(duration_s=50.0), MovingTarget(0.3)), v, speedup=10)
    assert len(where) == 2 and f.outcome.exit_code == 0, f.outcome
    assert f.stats["estimate_jump_brakes"] == 2 and f.stats["estimate_jumps_said_and_seen"] == 2, f.stats
    assert f.stats["estimate_jumps"] == 2 and f.stats["estimator_resets"] == 2, f.stats


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])  # (PX4: the pose goes out as ODOMETRY)
def test_that_an_estimate_that_freezes_while_the_pose_moves_brakes_then_lands_quoting_both(autopilot):
    from apf_gcs.core.errors import PoseDisagrees

    v = FakeVehicle(autopilot)
    frozen: list = []

    def freeze(t, pos):  # the autopilot's estimate stops following the pose it is given
        if not frozen and v.armed and v.pos[2] > 0.9 and t > 25.0:
            frozen.append(pos)
        return frozen[0] if frozen else pos

    v.estimate_of = freeze
    f = fly(Flight(config(duration_s=60.0, end_action="land"), MovingTarget(0.5), pose=TruePose(v)), v, speedup=10)
    assert isinstance(f.outcome.error, PoseDisagrees) and f.outcome.exit_code == 16, f.outcome
    assert f.stats["pose_disagreement_brakes"] > 0
    assert "pose and estimate disagree: the pose at (" in str(f.outcome.error) and "apart for over 2.5 s" in str(
        f.outcome.error)
    assert not v.armed and v.pos[2] == 0.0  # landed
    s = f.guard.estimate.summary()["pose_agreement"]
    assert s["max_m"] > 0.5 and s["median_m"] < 0.05


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_that_an_estimate_beyond_the_fence_with_the_pose_inside_is_a_disagreement_not_a_breach(autopilot):
    # PX4 SITL, its height from vision: the vision back after 2 s withheld, its height reset by 489 m (the
    # barometer's above the sea): the estimate "left" through the floor, the vehicle did not
    from apf_gcs.core.errors import PoseDisagrees

    v = FakeVehicle(autopilot)
    reset: list = []

    def height_reset(t, pos):
        if not reset and v.armed and v.pos[2] > 0.9 and t > 25.0:
            reset.append(t)
        return (pos[0], pos[1], pos[2] - 489.0) if reset else pos

    v.estimate_of = height_reset
    f = fly(Flight(config(duration_s=60.0, end_action="land", fence=Fence()), MovingTarget(0.5), pose=TruePose(v)), v,
            speedup=10)
    assert reset and isinstance(f.outcome.error, PoseDisagrees) and f.outcome.exit_code == 16, f.outcome
    said = str(f.outcome.error)
    assert said.startswith("pose and estimate disagree: the estimate at ("), said
    assert "is beyond the fence (fence breached: " in said and "the floor is" in said, said
    assert said.endswith("inside it (ENU m): landing"), said
    assert not any(k.startswith("fence_breach") for k in f.stats), f.stats
    assert not v.armed and v.pos[2] == 0.0  # landed


class TruePose:
    """A pose feed at the vehicle's true position, fresh always (the machine's view of --vehicle-pose)."""

    def __init__(self, vehicle: FakeVehicle) -> None:
        self.vehicle, self.last_rx_mono_s = vehicle, 0.0

    def sample(self, vehicle_time_s, now_mono_s):
        self.last_rx_mono_s = now_mono_s
        return TargetSample(tuple(self.vehicle.pos), tuple(self.vehicle.vel))


class LateFeed(TruePose):
    """A pose feed where the vehicle was ``late_s`` of vehicle time before (a queue that holds every sample)."""

    def __init__(self, vehicle: FakeVehicle, late_s: float) -> None:
        super().__init__(vehicle)
        self.late_s, self.past = late_s, []

    def sample(self, vehicle_time_s, now_mono_s):
        self.last_rx_mono_s = now_mono_s
        self.past.append((self.vehicle.t, tuple(self.vehicle.pos)))
        then = [p for t, p in self.past if t <= self.vehicle.t - self.late_s]
        return TargetSample(then[-1] if then else self.past[0][1], (0.0, 0.0, 0.0))


def test_that_a_pose_the_estimate_leaves_in_the_take_off_lands_it_there():
    from apf_gcs.core.errors import PoseDisagrees

    v = FakeVehicle("ardupilot")

    class LatePose(TruePose):  # the pose lags: once climbing, 1 m east of where the estimate (the truth) is
        def sample(self, vehicle_time_s, now_mono_s):
            s = super().sample(vehicle_time_s, now_mono_s)
            east = 1.0 if 0.3 < self.vehicle.pos[2] else 0.0
            return TargetSample((s.position_enu_m[0] + east, *s.position_enu_m[1:]), s.velocity_enu_m_s)

    f = fly(Flight(config(takeoff_alt_m=3.0, end_action="land"), StillTarget((1.0, 0.4, 3.0)), pose=LatePose(v)), v,
            speedup=10)
    assert isinstance(f.outcome.error, PoseDisagrees) and f.outcome.exit_code == 16, f.outcome
    assert "apart for over 0.5 s in the take-off: landing" in str(f.outcome.error)
    assert f.track_t0_ms is None and not v.armed  # never tracked; landed


@pytest.mark.parametrize(("climb_m", "late_s", "said"), [
    (0.4, 1.0, "pose feed late: the pose's track lags the estimate's by 1.0"),  # the two tracks lined up
    (1.0, 1.0, "m apart for over 0.5 s in the take-off (the pose lags the climb by 1.0"),  # apart before that
    (0.4, 3.0, "pose feed unclear: the pose's track did not line up with the estimate's at any lag of 0 to 1.2 s"),
])
def test_that_a_pose_feed_a_second_late_lands_in_the_take_off_naming_its_delay(climb_m, late_s, said):
    from apf_gcs.core.errors import PoseDisagrees

    v = FakeVehicle("ardupilot")

    f = fly(Flight(config(takeoff_alt_m=climb_m, end_action="land", duration_s=30.0), MovingTarget(0.5),
                   pose=LateFeed(v, late_s)), v, speedup=10)
    assert isinstance(f.outcome.error, PoseDisagrees) and f.outcome.exit_code == 16, f.outcome
    assert said in str(f.outcome.error), f.outcome
    assert f.track_t0_ms is None and not v.armed and v.pos[2] == 0.0  # it never tracked on the late pose: landed
    assert f.stats["pose_late"] == (1 if said.startswith("pose feed late") else 0)  # said once


def test_that_an_estimate_held_back_with_a_late_pose_lands_in_the_take_off_naming_the_pose_rising_after_it():
    # PX4 SITL on a pose 1 s late, its height from the pose: its estimate left the ground with the vehicle (its
    # IMU), then held there, held back further than the pose. The tracks never line up (the estimate does not
    # move) and the climb's lag is none (the pose overtakes the estimate); the pose rose 1 s after the estimate
    from apf_gcs.core.errors import PoseDisagrees

    v = FakeVehicle("px4")
    v.estimate_of = lambda t, pos: (pos[0], pos[1], min(pos[2], 0.15))

    f = fly(Flight(config(takeoff_alt_m=3.0, end_action="land", duration_s=30.0), StillTarget((0.0, 0.0, 3.0)),
                   pose=LateFeed(v, 1.0)), v, speedup=10)
    assert isinstance(f.outcome.error, PoseDisagrees) and f.outcome.exit_code == 16, f.outcome
    said = re.search(r"in the take-off \(the pose rose ([0-9.]+) s after the estimate: a late feed\): landing$",
                     str(f.outcome.error))
    assert said and 0.9 <= float(said[1]) <= 1.1, f.outcome
    assert f.track_t0_ms is None and not v.armed  # never tracked; landed


def test_that_a_disagreement_in_the_take_off_names_the_delay_found_in_its_landing():
    # PX4 SITL, its height from the late pose too: the distance rule acted before the tracks had lined up, and
    # the landing's descent lined them up at 1.06 s. The end names it; other ends are as they were said
    from apf_gcs.core.errors import FenceBreached, PoseDisagrees

    v = FakeVehicle("px4")
    watch = Flight(config(), StillTarget(), pose=TruePose(v)).guard.estimate
    said = "pose and estimate disagree: the pose at (0, 0), the estimate at (0, 0) (ENU m), 0.97 m apart " \
           "for over 0.5 s in the take-off: landing"
    assert watch.concluded(said, PoseDisagrees(said))[0] == said  # nothing found late: as said
    watch.delay.late_s = 1.06
    reason, error = watch.concluded(said, PoseDisagrees(said))
    assert reason == str(error) == said + " (the pose's track then found to lag the estimate's by 1.06 s: a late feed)"
    assert isinstance(error, PoseDisagrees)
    named = said.replace("take-off:", "take-off (the pose lags the climb by 1.10 s: a late feed):")
    assert watch.concluded(named, PoseDisagrees(named))[0] == named  # named already
    fence = FenceBreached("fence breached: 20.3 m from home", "land")
    assert watch.concluded("fence breached: 20.3 m from home", fence) == ("fence breached: 20.3 m from home", fence)


def test_that_a_fresh_pose_is_measured_on_the_climb_then_tracked_and_a_climb_too_small_to_measure_is_said():
    from apf_gcs.flight.phases.takeoff import TakeOff

    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(takeoff_alt_m=1.0, duration_s=20.0), MovingTarget(0.5), pose=TruePose(v)), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    delay = f.guard.estimate.summary()["pose_delay"]
    assert delay["measured"] >= 3 and delay["median_s"] <= 0.1 and "late_s" not in delay, delay
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(takeoff_alt_m=0.15, duration_s=20.0), StillTarget((0.0, 0.0, 0.15)), pose=TruePose(v)), v,
            speedup=10)
    said = [a.text for _, a in v.sent if isinstance(a, Say)]
    assert f.outcome.exit_code == 0, f.outcome
    assert f.guard.estimate.summary()["pose_delay"]["measured"] == 0
    assert any(t.startswith(f"warning: the pose's delay behind the estimate was not measured in "
                            f"{TakeOff.FEED_JUDGE_S:g} s at the altitude") for t in said), said


@pytest.mark.parametrize("pole_north_m, slipped", [(1.0, True), (4.0, False)])
def test_that_a_stall_within_an_obstacles_reach_longer_than_the_filters_reaction_is_no_measurement(pole_north_m,
                                                                                                 slipped):
    # 0.08 wall s at speed-up 10: 0.8 s of the vehicle's on one setpoint, far inside GUID_TIMEOUT's 3 s, but
    # longer than the 0.6 s the safety filter lets a multirotor react in: near the pole (0.4 m from its margin,
    # inside the field's 0.7 m reach) its premise broke; 3 m from the margin nothing depended on it
    v = FakeVehicle("ardupilot")
    v.params["GUID_TIMEOUT"] = 3.0
    pole = cylinder((1.0, 0.4 + pole_north_m), 0.3, margin_m=0.3)
    f = fly(Flight(config(duration_s=20.0, obstacles=(pole,)), StillTarget()), v, speedup=10,
            stall=stall_after(0.08, after_setpoints=200))
    sched = f.schedule.summary(3.0)
    assert 0.75 <= sched["longest_gap_s"] < 0.9, sched
    if slipped:
        assert isinstance(f.outcome.error, ScheduleSlipped) and f.outcome.exit_code == 14, f.outcome
        assert str(f.outcome.error).startswith("schedule slipped: within an obstacle's reach the vehicle flew 0.8")
        assert "(bound 0.6 s, the safety filter's reaction time)" in str(f.outcome.error)
        assert sched["near_obstacle_bound_s"] == 0.6 and sched["longest_gap_near_obstacle_s"] >= 0.75, sched
    else:
        assert f.outcome.exit_code == 0 and sched["slipped"] is None, (f.outcome, sched)
        assert sched["near_obstacle_bound_s"] is None and sched["longest_gap_near_obstacle_s"] == 0.0, sched
