"""The vehicle's own pose from an external system (flight/pose.py and the
machine's rules for it): what goes to each autopilot, in which frame, with
which timestamp and reset counter; the wait for the estimator to take it before
arming; the landing when it stops in flight; the motion-capture feed through
libmotioncapture's own mock system."""

import asyncio
import math
from collections import Counter
from types import SimpleNamespace

import pytest

from apf_gcs.core import frames
from apf_gcs.flight.machine import Flight
from apf_gcs.flight.pose import MocapFeed, PoseForwarder
from apf_gcs.flight.targets import LpsTarget, TargetSample
from apf_gcs.mavlink.autopilots import ARDUPILOT, PX4
from apf_gcs.testing.fakevehicle import FakeVehicle, StillTarget, config, fly


class Nav:
    """The link's external_nav, recording what was sent."""

    def __init__(self) -> None:
        self.sent: list = []

    def __getattr__(self, name):
        return lambda *args: self.sent.append((name, args))


def forwarder(profile, frame="enu"):
    feed = LpsTarget("127.0.0.1", 0, 1.0, frame=frame)
    link = SimpleNamespace(external_nav=Nav())
    flight = SimpleNamespace(profile=profile, v=SimpleNamespace(compid=1, yaw_enu_rad=0.25, armed=False),
                             stats=Counter())
    return PoseForwarder(feed, link, flight, 1, 1.0, (47.0, 8.0, 400.0)), feed, link.external_nav.sent


def test_that_ardupilot_gets_a_vision_position_estimate_in_ned_with_the_samples_own_timestamp():
    fwd, feed, sent = forwarder(ARDUPILOT)
    feed.feed(b'{"t": 12.5, "x": 1.0, "y": 2.0, "z": 0.5, "yaw": 0.3}', now_mono_s=0.0)  # east 1, north 2, up 0.5
    (name, (usec, p_ned, rpy, reset)), = sent
    assert name == "vision_position" and usec == 1_000_000 and reset == 0  # the sender's clock, from 1 s
    assert p_ned == pytest.approx((2.0, 1.0, -0.5)) and rpy[2] == pytest.approx(math.pi / 2 - 0.3)
    # with a measured velocity, VISION_SPEED_ESTIMATE too; without a yaw, the vehicle's own (its compass's)
    feed.feed(b'{"t": 12.6, "x": 1.0, "y": 2.0, "z": 0.5, "vx": 0.5, "vy": 0, "vz": -0.1}', now_mono_s=0.1)
    assert [s[0] for s in sent[1:]] == ["vision_position", "vision_speed"] and sent[1][1][0] == 1_100_000
    assert sent[1][1][2][2] == pytest.approx(frames.yaw_enu_to_ned(0.25))
    assert sent[2][1][1] == pytest.approx((0.0, 0.5, 0.1))


def test_that_px4_gets_odometry_in_local_ned_and_no_attitude_or_velocity_it_was_not_given():
    fwd, feed, sent = forwarder(PX4, frame="yup")
    feed.feed(b"1.0,1.0,2.0,3.0", now_mono_s=0.0)  # Y-up: east 1, up 2, south 3
    (name, (usec, p_ned, q, v_ned, reset)), = sent
    assert name == "odometry" and p_ned == pytest.approx((-3.0, 1.0, -2.0))
    assert all(math.isnan(c) for c in q) and all(math.isnan(c) for c in v_ned)
    feed.feed(b"1.1,1.0,2.0,3.0,0.5", now_mono_s=0.1)  # a yaw of 0.5 rad about up: ENU 0.5
    q = sent[-1][1][2]
    assert frames.quaternion_to_euler(q)[2] == pytest.approx(frames.yaw_enu_to_ned(0.5))


def test_that_a_jump_of_the_positioning_frame_steps_the_reset_counter():
    fwd, feed, sent = forwarder(ARDUPILOT)
    for k in range(5):
        feed.feed(f"{k * 0.1:.1f},{k * 0.01:.2f},0,1".encode(), now_mono_s=k * 0.1)
    feed.feed(b"0.5,2.0,0,1", now_mono_s=0.5)  # 2 m away in 0.1 s: re-calibrated (20 m/s: accepted)
    feed.feed(b"0.6,2.0,0,1", now_mono_s=0.6)
    assert [s[1][3] for s in sent] == [0, 0, 0, 0, 0, 1, 1]
    assert fwd.stats["pose_resets"] == 1


def test_that_samples_before_the_vehicle_is_known_are_counted_not_sent():
    fwd, feed, sent = forwarder(None)
    feed.feed(b"1,0,0,0", now_mono_s=0.0)
    assert sent == [] and fwd.stats["pose_before_heartbeat"] == 1


@pytest.mark.parametrize("profile, alt_m", [(PX4, 0.0), (ARDUPILOT, 400.0)])
def test_that_the_origin_goes_out_only_once_the_pose_flows_and_until_the_vehicle_reports_one(profile, alt_m):
    # PX4's EKF2 given SET_GPS_GLOBAL_ORIGIN before any ODOMETRY put its height the origin's altitude below the
    # pose (489.4 m on PX4 SIH, whose origin is 489.4 m up), and was never ready to arm. And it resets its vision
    # height as if its origin were at sea level (given 489.4 m, its estimate jumped 489 m down when the vision
    # came back from a gap): PX4 is given the origin at 0 m above the sea, ArduPilot at the one asked for
    import contextlib

    from apf_gcs.core.errors import LinkTimeout

    fwd, feed, sent = forwarder(profile)
    answered = asyncio.Event()

    class Sub:
        async def get(self, timeout_s):
            if answered.is_set():
                return "GPS_GLOBAL_ORIGIN"
            await asyncio.sleep(0.01)
            raise LinkTimeout("GPS_GLOBAL_ORIGIN", timeout_s)

    fwd.link.subscribe = lambda *a, **k: contextlib.nullcontext(Sub())

    async def run():
        task = asyncio.ensure_future(fwd.keep_origin())
        await asyncio.sleep(0.1)
        assert [n for n, _ in sent] == []  # no pose yet: no origin
        feed.feed(b"1.0,1.0,2.0,3.0", now_mono_s=0.0)
        await asyncio.sleep(0.1)
        origins = [a for n, a in sent if n == "origin"]
        assert len(origins) >= 2 and origins[0] == (1, 47.0, 8.0, alt_m), sent  # sent again until answered
        answered.set()
        await asyncio.sleep(0.1)
        n = len(sent)
        await asyncio.sleep(0.1)
        assert fwd.origin_known and len(sent) == n  # answered: no more
        task.cancel()

    asyncio.run(run())


def test_that_an_unanswered_origin_is_never_given_again_once_armed():
    # PX4's EKF2, given the origin again in flight (its answer lost on a busy link), moved its estimate 489 m
    import contextlib

    from apf_gcs.core.errors import LinkTimeout

    fwd, feed, sent = forwarder(PX4)

    class Sub:
        async def get(self, timeout_s):
            await asyncio.sleep(0.01)
            raise LinkTimeout("GPS_GLOBAL_ORIGIN", timeout_s)  # never answered

    fwd.link.subscribe = lambda *a, **k: contextlib.nullcontext(Sub())

    async def run():
        task = asyncio.ensure_future(fwd.keep_origin())
        feed.feed(b"1.0,1.0,2.0,3.0", now_mono_s=0.0)
        await asyncio.sleep(0.1)
        assert [n for n, _ in sent].count("origin") >= 2  # again and again, before arming
        fwd.vehicle.v.armed = True
        await asyncio.sleep(0.05)
        n = len(sent)
        await asyncio.sleep(0.1)
        assert len(sent) == n and fwd.stats["pose_origin_unanswered"] == 1
        task.cancel()

    asyncio.run(run())


class Pose:
    """A pose feed for the machine: fresh until ``lost``, at the vehicle's own position (or ``offset`` from it)."""

    def __init__(self, vehicle: FakeVehicle, offset=(0.0, 0.0, 0.0)) -> None:
        self.vehicle, self.offset, self.lost = vehicle, offset, False
        self.last_rx_mono_s = -math.inf

    def sample(self, vehicle_time_s, now_mono_s):
        if self.lost:
            return None
        self.last_rx_mono_s = now_mono_s
        p = self.vehicle.pos
        return TargetSample((p[0] + self.offset[0], p[1] + self.offset[1], p[2] + self.offset[2]), (0.0, 0.0, 0.0))


def test_that_the_flight_arms_only_once_the_estimate_has_taken_the_pose():
    v = FakeVehicle("ardupilot")
    pose = Pose(v, offset=(0.8, 0.0, 0.0))  # the EKF has not taken it: 0.8 m apart
    f = fly(Flight(config(ready_timeout_s=20.0), StillTarget(), pose=pose), v, speedup=10)
    assert f.outcome.exit_code == 4 and not v.armed
    assert ("the estimate to take the external pose (now 0.80 m from it, at most 0.5 m for 0.5 s)"
            in str(f.outcome.error))
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(), StillTarget(), pose=Pose(v)), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.outcome.reason == "mission complete"


def test_that_a_pose_lost_in_flight_lands_the_vehicle_and_ends_with_exit_11():
    v = FakeVehicle("px4")
    pose = Pose(v)

    def lose(flight, vehicle):
        if flight.tracking_time_s is not None and flight.tracking_time_s > 5.0:
            pose.lost = True
        return False
    f = fly(Flight(config(), StillTarget(), pose=pose), v, speedup=10, until=lose)
    f = fly(f, v, speedup=10)
    assert f.outcome.exit_code == 11 and f.outcome.reason.startswith("vehicle pose lost"), f.outcome
    assert v.profile.mode_name(v.mode) == "LAND" and f.stats["pose_lost"] == 1


def test_that_an_autopilot_that_stops_taking_the_pose_in_flight_is_a_lost_pose_not_a_lost_link():
    # PX4 sends no LOCAL_POSITION_NED once its EKF rejects the external position: the vehicle still talks
    # (ATTITUDE), so it is no lost link (exit 3) but a lost pose: it lands (exit 11). (The ArduPilot fake: the
    # PX4 one's offboard failsafe, 1 s without setpoints, comes before the 2 s link rule; on PX4 SITL it is
    # scaled by the speed-up, and apf-gcs comes first)
    v = FakeVehicle("ardupilot")

    def drop(flight, vehicle):
        if flight.tracking_time_s is not None and flight.tracking_time_s > 5.0:
            vehicle.ekf_s = 1e9  # its estimator no longer has a position
        return False
    f = fly(Flight(config(), StillTarget(), pose=Pose(v)), v, speedup=10, until=drop)
    f = fly(f, v, speedup=10)
    assert f.outcome.exit_code == 11, f.outcome
    assert "the autopilot's estimate has no position" in f.outcome.reason and f.stats["pose_not_taken"] == 1
    assert v.profile.mode_name(v.mode) == "LAND"
    # without --vehicle-pose the same silence is a lost link, as before
    v = FakeVehicle("ardupilot")
    f = fly(Flight(config(), StillTarget()), v, speedup=10, until=drop)
    f = fly(f, v, speedup=10)
    assert f.outcome.exit_code == 3


def test_that_a_motion_capture_body_is_read_through_libmotioncapture_in_the_systems_axes():
    pytest.importorskip("motioncapture", reason="the motioncapture package (apf-gcs[mocap], in [test])")

    async def read():
        # libmotioncapture's mock system: one body at x 1, y 2, z 3 (Y-up), turned 90 degrees about y
        c = math.sqrt(0.5)
        feed = MocapFeed("mock", f"drone(1,2,3,{c},0,{c},0)", "drone", 1.0, frame="yup")
        got = []
        feed.on_sample = lambda t, p, v, yaw: got.append((p, yaw))
        task = asyncio.create_task(feed.run())
        for _ in range(500):
            if len(got) >= 3:
                break
            await asyncio.sleep(0.01)
        task.cancel()
        return got, feed.stats
    got, stats = asyncio.run(read())
    assert len(got) >= 3, stats
    p, yaw = got[-1]
    assert p == pytest.approx((1.0, -3.0, 2.0)) and yaw == pytest.approx(math.pi / 2)


def test_that_an_unknown_motion_capture_body_is_counted_and_never_a_sample():
    pytest.importorskip("motioncapture", reason="the motioncapture package (apf-gcs[mocap], in [test])")

    async def read():
        feed = MocapFeed("mock", "drone(1,2,3,1,0,0,0)", "other", 1.0)
        task = asyncio.create_task(feed.run())
        for _ in range(500):
            if feed.stats["mocap_body_missing"] >= 3:
                break
            await asyncio.sleep(0.01)
        task.cancel()
        return feed
    feed = asyncio.run(read())
    assert feed.stats["mocap_body_missing"] >= 3 and feed.est.p is None
