"""The estimate's watchers (core/estimate.py): jumps it cannot have flown, and the pose it was given."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from apf_gcs.core import frames
from apf_gcs.core.estimate import FeedDelay, JumpDetector, LiftOff, PoseAgreement


def eastward(k: int) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """Sample k of a vehicle flying east at 1 m/s, 1.5 m up, 20 Hz."""
    t = 0.05 * k
    return t, (1.0 * t, 2.0, 1.5), (1.0, 0.0, 0.0)


def test_that_a_step_the_velocity_cannot_explain_is_a_jump_once_the_next_sample_confirms_it():
    d = JumpDetector()
    for k in range(50):
        assert d.add(*eastward(k)) == (True, None)
    t, p, v = eastward(50)
    assert d.add(t, (p[0], p[1] + 20.0, p[2]), v) == (False, None)  # the first off the track: held back
    t, p, v = eastward(51)
    accepted, jump = d.add(t, (p[0], p[1] + 20.0, p[2]), v)  # the second agrees with it: a jump
    assert accepted
    assert_allclose(jump, (0.0, 20.0, 0.0), atol=1e-9)  # north 20 m, as the relay put it
    for k in range(52, 60):
        t, p, v = eastward(k)
        assert d.add(t, (p[0], p[1] + 20.0, p[2]), v) == (True, None)  # the new track, no more jumps


def test_that_one_sample_off_the_track_is_an_outlier_dropped_not_a_jump():
    d = JumpDetector()
    for k in range(20):
        d.add(*eastward(k))
    t, p, v = eastward(20)
    assert d.add(t, (p[0] - 3.0, p[1], p[2]), v) == (False, None)
    assert d.add(*eastward(21)) == (True, None)


@pytest.mark.parametrize("dt_s, off_m, jump", [(0.05, 0.49, False), (0.05, 0.6, True), (1.0, 5.4, False)])
def test_that_the_bound_is_half_a_metre_plus_what_an_acceleration_explains(dt_s, off_m, jump):
    d = JumpDetector()
    d.add(0.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    accepted, _ = d.add(dt_s, (1.0 * dt_s + off_m, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert accepted is not jump  # 0.5 m + 5 dt^2: a long gap allows more (5.5 m after 1 s)


# issue 33's flight (ArduCopter SITL, a pose 1 s late): wall s at speed-up 5, the pose sent and the estimate
# received nearest in time, NED x, y metres
LATE_FEED = [(3.22, (0.01, -0.00), (0.40, 0.40)), (3.81, (1.93, 1.93), (1.13, 1.03)),
             (4.40, (-5.13, -5.41), (-1.44, -1.06)), (4.72, (-4.94, -8.80), (1.46, 1.31)),
             (5.61, (-11.37, -25.95), (0.50, 0.54)), (5.91, (-14.94, -34.47), (-12.53, -28.54)),
             (7.44, (-38.58, -68.98), (-31.99, -63.38))]


def test_that_the_late_feeds_flight_would_have_braked_by_3_9_s():
    watch = PoseAgreement(agree_m=0.5, agree_s=0.3, recover_s=2.0)
    verdicts = []
    for wall_s, (px, py), (ex, ey) in LATE_FEED:
        t = wall_s * 5.0  # vehicle time
        watch.sent(t, frames.ned_to_enu((px, py, -1.0)))
        verdicts.append((wall_s, watch.compare(t, frames.ned_to_enu((ex, ey, -1.0)))))
    # the take-off's 0.6 m starts the clock; by the next pair (3.81 s: 1.2 m, 2.95 s of vehicle time on) it acts
    first = next(w for w, v in verdicts if v is not None)
    assert verdicts[0] == (3.22, None) and first == 3.81 <= 3.9
    s = watch.summary()
    assert s["compared"] == 7 and s["max_m"] == pytest.approx(29.0, abs=0.05)
    assert watch.last[0] == pytest.approx(8.7, abs=0.1)  # (the table rounds each coordinate)


def test_that_the_estimate_is_compared_with_the_pose_interpolated_at_its_own_time():
    watch = PoseAgreement(agree_m=0.5, agree_s=0.3, recover_s=2.0)
    for k in range(100):  # poses of a vehicle flying east at 2 m/s, forwarded at 20 Hz for 5 s
        watch.sent(0.05 * k, (2.0 * 0.05 * k, 0.0, 1.0))
    # an estimate 0.2 s behind the newest pose (the EKF's delay) is where the pose was then: no disagreement
    assert watch.pose_at(1.725) == pytest.approx((3.45, 0.0, 1.0))
    assert watch.compare(1.75, (3.5, 0.1, 1.0)) is None and watch.last[0] == pytest.approx(0.1)
    assert watch.pose_at(-0.1) is None and watch.pose_at(6.0) is None  # nothing known then
    for t in (1.8, 1.9, 2.0, 2.1):  # the estimate freezes while the vehicle flies on
        verdict = watch.compare(t, (3.5, 0.0, 1.0))
    assert verdict is None  # 0.1 ... 0.7 m apart: beyond 0.5 m only since 2.1 s
    assert watch.compare(2.15, (3.5, 0.0, 1.0)) == "brake"  # 0.8 m: past 1.5 x 0.5 m, at once
    assert watch.compare(4.45, (3.5, 0.0, 1.0)) == "land" and watch.agreed_for(4.45) == 0.0


def test_that_a_steady_disagreement_brakes_after_agree_s_in_flight_but_in_the_climb_never_at_once():
    watch = PoseAgreement(agree_m=0.5, agree_s=0.3, recover_s=2.0)
    for k in range(100):
        watch.sent(0.05 * k, (0.0, 0.0, 1.0))
    assert [watch.compare(t, (0.6, 0.0, 1.0)) for t in (1.0, 1.2, 1.3)] == [None, None, "brake"]  # 0.6 m
    climb = PoseAgreement(agree_m=0.5, agree_s=0.3, recover_s=2.0)
    for k in range(100):
        climb.sent(0.05 * k, (0.0, 0.0, 0.0))
    assert [climb.compare(t, (0.0, 0.0, 1.0), vertical=True) for t in (1.0, 1.2, 1.3)] == [None, None, "brake"]


def climb_then_east(t: float) -> tuple[float, float, float]:
    """A take-off's 0.5 m climb from 2 s (0.6 s long), then east at 0.5 m/s from 4 s: ENU m."""
    return (0.5 * max(0.0, t - 4.0), 0.0, 0.5 * min(1.0, max(0.0, (t - 2.0) / 0.6)))


def measured(delay_s: float, estimate_of=climb_then_east, seconds: float = 8.0) -> tuple[FeedDelay, float | None]:
    """A FeedDelay fed 20 Hz estimates of the truth (``estimate_of``) and the poses forwarded with them, each the
    truth ``delay_s`` before, with 5 mm of noise; and the vehicle time at which it found the feed late."""
    import numpy as np

    rng = np.random.default_rng(1)
    fd, found, times, poses = FeedDelay(max_delay_s=0.25), None, [], []
    for k in range(int(20 * seconds)):
        t = 0.05 * k
        times.append(t)
        poses.append(tuple(c + rng.normal(0.0, 0.005) for c in climb_then_east(t - delay_s)))
        fd.add(t, estimate_of(t))
        fd.measure(times, poses)
        found = t if found is None and fd.late_s is not None else found
    return fd, found


@pytest.mark.parametrize("delay_s", [0.3, 0.5, 1.0])
def test_that_a_pose_later_than_an_estimator_fuses_is_found_late_in_the_take_offs_climb(delay_s):
    fd, found = measured(delay_s)
    assert fd.late_s == pytest.approx(delay_s, abs=0.05)
    assert found is not None and found < 4.5  # from the climb (2-2.6 s) alone, before the vehicle went anywhere
    assert fd.summary()["median_s"] == pytest.approx(delay_s, abs=0.05)


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.1, 0.2])
def test_that_a_pose_within_the_estimators_delay_is_measured_and_not_late(delay_s):
    fd, found = measured(delay_s)
    assert found is None and fd.late_s is None
    assert fd.summary()["median_s"] == pytest.approx(delay_s, abs=0.03)


def test_that_an_offset_height_is_no_delay_and_a_still_vehicle_says_nothing():
    fd, _ = measured(0.02, estimate_of=lambda t: (climb_then_east(t)[0], 0.0, climb_then_east(t)[2] + 0.7))
    assert fd.late_s is None and fd.summary()["median_s"] == pytest.approx(0.02, abs=0.03)  # a barometer's 0.7 m
    still, _ = measured(1.0, estimate_of=lambda t: (0.0, 0.0, 0.0), seconds=1.9)  # on the ground: no motion
    assert still.summary()["measured"] == 0 and still.late_s is None


def test_that_an_estimate_that_freezes_is_no_late_feed():
    fd, _ = measured(0.02, estimate_of=lambda t: climb_then_east(min(t, 5.0)))  # it stops following the pose
    assert fd.late_s is None


def test_that_a_climb_seen_late_in_the_pose_gives_its_lag_at_once():
    fd = FeedDelay(max_delay_s=0.25)
    for k in range(60):  # the estimate climbs 0.5 m from 2 s to 2.6 s (20 Hz)
        fd.add(0.05 * k, climb_then_east(0.05 * k))
    assert fd.climb_lag(2.95, climb_then_east(2.95 - 0.8)[2]) == pytest.approx(0.8, abs=0.01)  # the pose 0.8 s late
    assert fd.climb_lag(2.95, 0.6) == 0.0  # higher than the estimate: no lag
    assert fd.climb_lag(2.95, -0.1) is None  # lower than it ever was


def test_that_px4s_odometry_reset_counter_is_counted_across_its_wrap_and_a_vision_loopback_is_not_read():
    from apf_gcs.flight.vehicle import Seen, VehicleState
    from apf_gcs.mavlink.decode import decode
    from apf_gcs.mavlink.dialect import mavlink as m2

    def odometry(counter, estimator=m2.MAV_ESTIMATOR_TYPE_AUTOPILOT):  # as PX4 SIH sent its own (type 8)
        nan21 = [float("nan")] * 21
        return decode(m2.MAVLink_odometry_message(0, m2.MAV_FRAME_LOCAL_NED, m2.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0,
                                                  [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, nan21, nan21,
                                                  counter, estimator, 100))

    assert odometry(7, m2.MAV_ESTIMATOR_TYPE_VISION) is None  # (PX4's MAV_ODOM_LP: the vision fed back)
    v = VehicleState()
    v.compid = 1
    seen = [v.update(odometry(c), 1, 0.0) for c in (254, 254, 255, 1)]
    assert seen == [Seen.OTHER, Seen.OTHER, Seen.ESTIMATOR_RESET, Seen.ESTIMATOR_RESET]
    assert v.stats["estimator_resets"] == 3 and v.estimator_resets == 1  # 254 -> 255 -> 0 -> 1


def climb(lift: LiftOff, t0_s: float, t1_s: float, est_rose_s: float, pose_rose_s: float) -> None:
    """The take-off from t0_s to t1_s at 50 Hz, each track rising 0.5 m/s from its rise time (the estimate 0.3 m
    up on the ground, the pose 0.05 m: their grounds differ)."""
    for k in range(round((t1_s - t0_s) * 50) + 1):
        t = t0_s + 0.02 * k
        lift.climb(t, 0.3 + 0.5 * max(0.0, t - est_rose_s), t, 0.05 + 0.5 * max(0.0, t - pose_rose_s))


def test_that_the_pose_rising_after_the_estimate_gives_the_feeds_delay_and_its_least_before_it_rises():
    # PX4 on a pose 1 s late: the estimate left the ground at 15.45 s, the pose at 16.4 s (each 0.1 m up 0.2 s on)
    lift = LiftOff()
    lift.ground(0.3, 0.05)
    assert lift.lag_s(15.0) is None  # neither has risen
    climb(lift, 15.0, 16.0, est_rose_s=15.45, pose_rose_s=16.4)
    lag, least = lift.lag_s(16.0)
    assert least and lag == pytest.approx(0.36, abs=0.021)  # only the least it can be: the pose is still down
    climb(lift, 16.0, 17.0, est_rose_s=15.45, pose_rose_s=16.4)
    lag, least = lift.lag_s(17.0)
    assert not least and lag == pytest.approx(0.95, abs=0.021)
    assert lift.lag_s(30.0) == (lag, False)  # the rise times stay
    lift.ground(0.3, 0.05)  # down again: a new take-off
    assert lift.lag_s(30.0) is None


def test_that_a_pose_rising_first_or_a_climb_without_a_ground_gives_no_delay():
    lift = LiftOff()
    lift.ground(0.3, 0.05)
    climb(lift, 15.0, 17.0, est_rose_s=16.0, pose_rose_s=15.5)  # the pose first (an estimator slow on its own)
    assert lift.lag_s(17.0) is None
    unseen = LiftOff()  # the take-off's climb with no ground seen before it: nothing to rise from
    climb(unseen, 15.0, 17.0, est_rose_s=15.2, pose_rose_s=16.2)
    assert unseen.lag_s(17.0) is None
