"""The speed and acceleration limit on every command (core/limits.py), and the schedule's judgement of
what went out (flight/schedule.py)."""

from __future__ import annotations

import math
import re

import pytest
from numpy.testing import assert_allclose

from apf_gcs.core.limits import CommandLimiter, SpeedLimits, capped
from apf_gcs.flight.schedule import BRAKE_S, Schedule


def test_that_the_cap_keeps_the_horizontal_direction_and_clips_each_vertical_way():
    lim = SpeedLimits(horizontal_m_s=2.0, up_m_s=1.0, down_m_s=0.5)
    v, changed = capped((3.0, -4.0, 2.0), lim)  # 5 m/s east-south-east, climbing at 2
    assert changed
    assert_allclose(v, (1.2, -1.6, 1.0))  # 2 m/s along (0.6, -0.8)
    assert capped((0.0, 0.0, -3.0), lim) == ((0.0, 0.0, -0.5), True)
    assert capped((1.0, 1.0, 0.2), lim) == ((1.0, 1.0, 0.2), False)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_that_a_limit_must_be_a_positive_number(bad):
    with pytest.raises(ValueError, match="horizontal_m_s must be a number > 0"):
        SpeedLimits(horizontal_m_s=bad)


def test_that_a_step_of_the_feed_forward_is_ramped_at_the_acceleration_limit_from_the_measured_velocity():
    lim = CommandLimiter(SpeedLimits(horizontal_m_s=10.0, accel_m_s2=2.0))
    lim.reset(0.0, (0.5, 0.0, 0.0))  # flying east at 0.5 m/s when tracking begins
    out = [lim.feed_forward(0.05 * k, (0.0, 3.0, 0.2)) for k in range(1, 60)]  # the target: 3 m/s north at once
    steps = [math.dist(a[:2], b[:2]) for a, b in zip([(0.5, 0.0, 0.0)] + out, out, strict=False)]
    assert max(steps) <= 2.0 * 0.05 + 1e-12  # never more than a_max dt between two periods
    assert_allclose(out[-1], (0.0, 3.0, 0.2), atol=1e-12)  # and it gets there (|dv| 3.04 m/s in 1.52 s)
    first_reached = next(k for k, v in enumerate(out, 1) if math.dist(v, (0.0, 3.0, 0.2)) < 1e-9)
    assert first_reached == math.ceil(math.hypot(0.5, 3.0) / (2.0 * 0.05))
    assert all(v[2] == 0.2 for v in out)  # the vertical part is not ramped
    assert lim.accel_limited == first_reached - 1 and lim.speed_limited == 0


def test_that_a_long_gap_starts_the_ramp_afresh_and_the_same_moment_allows_no_change():
    lim = CommandLimiter(SpeedLimits(accel_m_s2=1.0))
    lim.reset(0.0, (0.0, 0.0, 0.0))
    assert lim.feed_forward(0.0, (0.0, -2.0, 0.0)) == (0.0, 0.0, 0.0)  # no time has passed: no change
    assert lim.feed_forward(5.0, (4.0, 0.0, 0.0)) == (4.0, 0.0, 0.0)  # 5 s later: nothing to ramp from
    lim.reset(6.0, None)  # (no measured velocity: nothing to ramp from either)
    assert lim.feed_forward(6.05, (0.0, 3.0, 0.0)) == (0.0, 3.0, 0.0)


def test_that_the_summary_counts_what_bit():
    lim = CommandLimiter(SpeedLimits(horizontal_m_s=1.0, accel_m_s2=100.0))
    lim.reset(0.0, None)
    lim.cap((3.0, 0.0, 0.0))
    lim.cap((0.5, 0.0, 0.0))
    s = lim.summary()
    assert (s["commands"], s["speed_limited"], s["accel_limited"]) == (2, 1, 0)
    assert (s["max_speed_m_s"], s["max_up_m_s"]) == (1.0, None)  # JSON has no infinity


def test_that_the_schedule_counts_late_periods_only_where_setpoints_were_dropped():
    s = Schedule(0.05, 10.0, max_late=0.2, max_gap_s=None)
    for t in range(0, 1000, 50):
        s.sent(t)
    s.sent(1200)  # a position lost on the link: a gap, but none of ours
    s.sent(1500, dropped=5)  # a backlog read at once: ours
    assert (s.periods, s.late, s.longest_gap_s) == (21, 1, 0.3)
    assert s.slipped() is None
    assert s.slipped(autopilot_timeout_s=0.3) == ("schedule slipped: the vehicle flew 0.30 s on one setpoint "
                                                  "(bound 0.3 s, the autopilot's setpoint timeout)")
    for t in (1550, 1650, 1750):  # on time, then two 100 ms gaps over dropped setpoints
        s.sent(t, dropped=1)
    assert (s.periods, s.late, s.slipped()) == (24, 3, None)  # 12.5 % late


def test_that_the_late_fraction_past_its_bound_is_a_slipped_schedule():
    s = Schedule(0.05, 10.0, max_late=0.1, max_gap_s=None)
    for k in range(100):
        s.sent(100 * k, dropped=1)  # every other period dropped
    assert s.late == 99 and s.slipped() == "schedule slipped: 99 of 99 control periods late (100 %, bound 10 %)"


def test_that_answers_slower_than_a_period_in_one_stretch_are_a_slipped_schedule_however_few_in_all():
    # at speed-up 5 a period of 50 ms of vehicle time is 10 ms of the wall's: a loaded machine's answers of
    # 12-40 ms leave the vehicle that much longer on an older setpoint, though every position is answered
    s = Schedule(0.05, 5.0, max_late=0.2, max_gap_s=None, max_slow=0.15)
    for t in range(0, 60_000, 50):  # a minute: all answered in 2 ms of wall time, but for 2 s of it, in 30 ms
        s.answered(t, 0.030 if 20_000 <= t < 22_000 else 0.002)
    assert (s.answers, s.slow) == (1200, 40)  # 3 % of the flight
    assert s.worst_slow == (40, 100) and s.slowest_answer_s == pytest.approx(0.15)  # 40 % of its worst 5 s
    assert s.slipped() == ("schedule slipped: in its worst 5 s, 40 of 100 setpoints went out more than one "
                           "control period (50 ms of vehicle time) after the position they answer (40 %, bound "
                           "15 %); the slowest 0.15 s")
    summary = s.summary(None)
    assert (summary["slow_answers"], summary["worst_slow_fraction"], summary["slow_window_s"]) == (40, 0.4, 5.0)


def test_that_answers_slow_now_and_then_are_no_slipped_schedule_and_a_flights_first_moment_is_not_judged_alone():
    s = Schedule(0.05, 10.0, max_late=0.2, max_gap_s=None, max_slow=0.15)
    s.answered(0, 0.2)  # the first answer slow: one of one, but no window is judged on a moment
    s.answered(50, 0.001)
    assert s.worst_slow == (0, 0) and s.slipped() is None
    for k in range(2, 600):
        s.answered(50 * k, 0.006 if k % 10 == 0 else 0.001)  # 60 ms of vehicle time, one answer in ten
    assert s.slow == 60 and 0.1 <= s.worst_slow_fraction <= 0.12 and s.slipped() is None


def test_that_a_stall_of_the_loop_brakes_its_backlog_and_then_a_little_more():
    s = Schedule(0.05, 10.0, max_late=0.2, max_gap_s=None)
    now, t = 100.0, 0
    for _ in range(20):  # on time: 50 ms of vehicle time, 5 ms of wall time apart
        assert not s.braking(t, now)
        t, now = t + 50, now + 0.005
    now += 1.0  # the process stops for a wall second: 10 s of vehicle time
    backlog = [s.braking(t + 50 * k, now + 1e-4 * k) for k in range(200)]
    assert all(backlog) and s.stalls == 1 and s.longest_stall_s == pytest.approx(10.0, abs=0.1)
    t, now = t + 50 * 200, now + 0.03  # the backlog is read; the next positions come one by one
    after = []
    for _ in range(5):
        after.append(s.braking(t, now))
        t, now = t + 50, now + 0.005
    assert after == [True, True, False, False, False]  # BRAKE_S (0.1 s) after the backlog's newest
    assert BRAKE_S == 0.1 and s.brakes == 202


def test_that_the_governor_holds_the_acceleration_along_the_velocity_to_the_room_left():
    from apf_gcs.core.airframe import GOVERNOR_LAG_S, governed

    # flying north-east at 1.4 m/s under a 1.5 m/s limit: 0.1 m/s of room, 0.25 m/s^2 along it, no more
    v = (1.4 / 2 ** 0.5, 1.4 / 2 ** 0.5)
    a = governed((3.0, 3.0), v, 1.5)
    assert_allclose(a, (0.1 / GOVERNOR_LAG_S / 2 ** 0.5,) * 2, atol=1e-12)
    # across the velocity (a turn) untouched; below the limit with room, untouched; beyond it, a brake
    assert_allclose(governed((-2.0, 2.0), v, 1.5), (-2.0, 2.0), atol=1e-12)
    assert governed((1.0, 0.0), (0.5, 0.0), 1.5) == (1.0, 0.0)
    assert governed((0.0, 0.0), (0.0, 2.0), 1.5)[1] == pytest.approx(-0.5 / GOVERNOR_LAG_S)
    assert governed((5.0, 5.0), (0.0, 0.0), 1.5) == (5.0, 5.0)  # at rest: no direction to hold


@pytest.mark.parametrize("ran_s, whose", [(0.01, "held off the CPU by the machine's other work, or blocked"),
                                          (0.95, "busy with its own work")])
def test_that_a_slipped_schedule_says_whose_its_longest_stall_was_from_the_loops_cpu_time(ran_s, whose):
    cpu = [0.0]
    s = Schedule(0.05, 2.0, max_late=0.2, max_gap_s=None, cpu_s=lambda: cpu[0])
    now, t = 10.0, 0
    for _ in range(10):  # on time, each period's 1 ms of CPU
        s.braking(t, now)
        s.sent(t)
        t, now, cpu[0] = t + 50, now + 0.025, cpu[0] + 0.001
    now, cpu[0] = now + 1.0, cpu[0] + ran_s  # a wall second (2 s of vehicle time) with ran_s of CPU in it
    t += 2000
    s.braking(t, now)
    s.sent(t, dropped=40)
    assert s.stalls == 1 and s.longest_stall_cpu_s == pytest.approx(ran_s + 0.001, abs=1e-9)
    assert s.summary(None)["longest_stall_cpu_s"] == round(ran_s + 0.001, 3)
    said = s.slipped(autopilot_timeout_s=1.0)
    assert said is not None and said.startswith("schedule slipped: the vehicle flew 2.05 s on one setpoint")
    assert s.longest_stall_s == pytest.approx(2.05)  # vehicle s: the wall's 1.025 s at the speed-up 2
    m = re.search(r"; in its longest stall, (\d+\.\d\d) s of wall time, apf-gcs's loop ran (\d+\.\d\d) s: (.*)$", said)
    assert m is not None, said
    assert float(m[1]) == pytest.approx(1.025, abs=0.006) and float(m[2]) == pytest.approx(ran_s, abs=0.006)
    assert m[3] == whose


def test_that_a_slipped_wall_paced_flight_is_flown_again_at_half_the_speed_up_and_a_sound_one_is_not(capsys):
    # the tests' helper (testing.procs.soundly): a loaded machine's slipped flight is no measurement, so it is
    # flown again, slower, saying so, three flights at most; a flight that failed otherwise is reported as it
    # ended, never re-flown, unless its test judges it by what its summary says (said_slipped: a lost target's
    # exit 6 whose schedule slipped, a formation's vehicle's)
    from apf_gcs.testing.procs import soundly
    from apf_gcs.testing.sitl import said_slipped

    asked: list[int] = []

    def fly(ends):
        def flight(speedup):
            asked.append(speedup)
            rc = ends.pop(0)
            return rc, {"error": "schedule slipped: ..."} if rc == 14 else {"error": "other", **extra.pop(0)}, ""
        return flight

    extra: list[dict] = [{}]
    assert soundly(fly([14, 0]), 10)[0] == 0 and asked == [10, 5]
    said = capsys.readouterr().out
    assert "at speed-up 10 the machine was too busy (schedule slipped: ...): flying again at 5" in said
    asked.clear()
    assert soundly(fly([14, 14, 14]), 8)[0] == 14 and asked == [8, 4, 2]  # three flights at most
    asked.clear()
    assert soundly(fly([14, 14]), 2)[0] == 14 and asked == [2, 1]  # and never below speed-up 1
    asked.clear()
    extra[:] = [{}]
    assert soundly(fly([12]), 10)[0] == 12 and asked == [10]
    asked.clear()
    extra[:] = [{"schedule": {"slipped": "schedule slipped: 9 of 10 control periods late"}}]
    assert soundly(fly([6]), 8)[0] == 6 and asked == [8]  # an exit 6 is its own end
    asked.clear()
    extra[:] = [{"schedule": {"slipped": "schedule slipped: 9 of 10 control periods late"}}, {"schedule_slipped": [2]},
                {}]
    assert soundly(fly([6, 6, 6]), 8, judge=said_slipped)[0] == 6 and asked == [8, 4, 2]  # unless said slipped
    said = capsys.readouterr().out
    assert "at speed-up 8 the machine was too busy (schedule slipped: 9 of 10 control periods late)" in said
    assert "at speed-up 4 the machine was too busy (vehicle [2]'s schedule slipped)" in said


def test_that_a_sparse_stretch_of_answers_is_not_judged_on_a_few():
    # a landing's last answers, seconds apart: one slow of two is no 50 % of a window (a fresh clone's suite)
    s = Schedule(0.05, 10.0, max_late=0.2, max_gap_s=None, max_slow=0.15)
    s.answered(0, 0.001)
    s.answered(2600, 0.17)
    s.answered(4900, 0.001)
    assert s.worst_slow == (0, 0) and s.slipped() is None


def test_that_a_gap_within_an_obstacles_reach_is_judged_by_the_filters_reaction_time_and_elsewhere_not():
    s = Schedule(0.05, 10.0, max_late=0.2, max_gap_s=None)
    for t in range(0, 1000, 50):
        s.sent(t, near_bound_s=0.6 if t >= 500 else None)
    s.sent(1700, dropped=10)  # 0.75 s on one setpoint, far from any obstacle: within the autopilot's 3 s
    assert s.near_gap == (0.05, 0.6) and s.slipped(autopilot_timeout_s=3.0) is None
    s.sent(2300, dropped=10, near_bound_s=0.6)  # 0.6 s of it within an obstacle's reach: as long as the bound
    assert s.slipped(autopilot_timeout_s=3.0) == ("schedule slipped: within an obstacle's reach the vehicle flew "
                                                  "0.60 s on one setpoint (bound 0.6 s, the safety filter's "
                                                  "reaction time)")
    summary = s.summary(3.0)
    assert (summary["longest_gap_near_obstacle_s"], summary["near_obstacle_bound_s"]) == (0.6, 0.6)
