"""Target sources: parsing, rejection and counting, the velocity filter, and
the MAVLink target's frame conversions."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from apf_gcs.core import frames
from apf_gcs.core.mission import load_mission
from apf_gcs.flight.targets import (LpsTarget, MavlinkTarget, MissionTarget, VelocityEstimator, parse_lps_line,
                                    parse_lps_sample)

from apf_gcs.mavlink.dialect import mavlink as m2  # noqa: E402 - the generated MAVLink 2 module

ENC = m2.MAVLink(None, srcSystem=2, srcComponent=1)


@pytest.mark.parametrize(("line", "want"), [
    ('{"t": 1.5, "x": 1, "y": 2, "z": 0.5}', (1.5, (1.0, 2.0, 0.5), None)),
    ('{"t": 1.5, "x": 1, "y": 2, "z": 0.5, "vx": 0.1, "vy": 0, "vz": -0.2}', (1.5, (1.0, 2.0, 0.5), (0.1, 0.0, -0.2))),
    ("1.5,1,2,0.5", (1.5, (1.0, 2.0, 0.5), None)),
    ("1.5,1,2,0.5,0.1,0,-0.2", (1.5, (1.0, 2.0, 0.5), (0.1, 0.0, -0.2))),
])
def test_lps_lines_parse(line, want):
    assert parse_lps_line(line) == want


@pytest.mark.parametrize(("line", "yaw", "q"), [
    ('{"t": 1, "x": 1, "y": 2, "z": 3, "yaw": 0.5}', 0.5, None),
    ("1,1,2,3,0.5", 0.5, None),
    ("1,1,2,3,0,0,0,0.5", 0.5, None),
    ('{"t": 1, "x": 1, "y": 2, "z": 3, "qw": 0.7071, "qx": 0, "qy": 0.7071, "qz": 0}', None, (0.7071, 0, 0.7071, 0)),
])
def test_lps_lines_carry_a_yaw_or_a_quaternion(line, yaw, q):
    s = parse_lps_sample(line)
    assert s is not None and s.position == (1.0, 2.0, 3.0) and s.yaw_rad == yaw
    assert (s.q_wxyz is None) == (q is None) and (q is None or s.q_wxyz == pytest.approx(q))


def test_that_a_y_up_feed_is_turned_into_enu_position_velocity_and_yaw():
    # OptiTrack's default axes: x east, y up, z south. An asymmetric point, velocity and yaw
    feed = LpsTarget("127.0.0.1", 0, 1.0, frame="yup")
    got = []
    feed.on_sample = lambda t, p, v, yaw: got.append((p, v, yaw))
    # the body turned 0.5 rad about y (up): counter-clockwise seen from above, as a +0.5 rad ENU yaw
    half = 0.25
    feed.feed(f'{{"t": 1, "x": 1, "y": 2, "z": 3, "vx": 0.1, "vy": 0.2, "vz": 0.3, '
              f'"qw": {math.cos(half)}, "qx": 0, "qy": {math.sin(half)}, "qz": 0}}'.encode(), now_mono_s=0.0)
    feed.feed(b"2,1,2,3,0,0,0,-0.5", now_mono_s=1.0)
    (p, v, yaw), (_, _, yaw2) = got
    assert p == pytest.approx((1.0, -3.0, 2.0)) and v == pytest.approx((0.1, -0.3, 0.2))
    assert yaw == pytest.approx(0.5) and yaw2 == pytest.approx(-0.5)
    ned = LpsTarget("127.0.0.1", 0, 1.0, frame="ned")  # x north, y east, z down; yaw clockwise from north
    ned.on_sample = lambda t, p, v, yaw: got.append((p, v, yaw))
    ned.feed(b"1,1,2,3,0.5", now_mono_s=0.0)
    assert got[-1][0] == pytest.approx((2.0, 1.0, -3.0)) and got[-1][2] == pytest.approx(math.pi / 2 - 0.5)


@pytest.mark.parametrize("line", ['{"t": 1}', '{"t": 1, "x": "a", "y": 2, "z": 3}', "[1, 2, 3, 4]", "1,2,3",
                                  "1,2,3,4,5,6", "1,2,3,4,5,6,7,8,9", "a,b,c,d",
                                  '{"t": 1, "x": 1, "y": 2, "z": 3, "yaw": 0, "qw": 1, "qx": 0, "qy": 0, "qz": 0}',
                                  '{"t": 1, "x": 1, "y": 2, "z": 3, "qw": 0, "qx": 0, "qy": 0, "qz": 0}',
                                  '{"t": 1, "x": 1, "y": 2, "z": 3, "qw": 1, "qx": 0}', "1,2,3,4,1e9",
                                  '{"t": true, "x": 1, "y": 2, "z": 3}', "{", '"x"'])
def test_malformed_lps_lines_are_refused(line):  # (two attitudes, a zero or partial quaternion, a yaw of 1e9)
    assert parse_lps_line(line) is None


@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_every_line_of_any_datagram_is_accepted_or_counted(data):
    t = LpsTarget("127.0.0.1", 0, 1.0)
    t.feed(data)
    assert t.stats["datagrams"] == 1
    rejected = sum(v for k, v in t.stats.items() if k.startswith("rejected"))
    try:
        lines = [ln for ln in data.decode("utf-8").splitlines() if ln.strip()]
    except UnicodeDecodeError:
        assert rejected == 1 and t.stats["accepted"] == 0
        return
    assert t.stats["accepted"] + rejected == len(lines)


def test_estimator_rejects_and_counts_bad_samples():
    e = VelocityEstimator(tau_s=0.3)
    assert e.add(0.0, (0, 0, 1))
    assert not e.add(0.0, (0.1, 0, 1))  # duplicate
    assert not e.add(-1.0, (0.1, 0, 1))  # out of order
    assert not e.add(0.1, (math.nan, 0, 1))  # non-finite
    assert not e.add(0.1, (0, 0, 1), (math.inf, 0, 0))
    assert not e.add(0.1, (100.0, 0, 1))  # 1000 m/s: a jump
    assert e.add(0.1, (0.1, 0, 1))
    assert dict(e.stats) == {"accepted": 2, "rejected_duplicate": 1, "rejected_out_of_order": 1,
                             "rejected_non_finite": 2, "rejected_jump": 1}


def test_estimator_converges_to_the_true_velocity_with_the_documented_lag():
    e = VelocityEstimator(tau_s=0.3)
    for k in range(200):  # 0.5 m/s east, 0.2 m/s down, sampled at 20 Hz
        t = k * 0.05
        e.add(t, (0.5 * t, 0.0, 2.0 - 0.2 * t))
    assert_allclose(e.velocity, (0.5, 0.0, -0.2), atol=1e-9)
    # one time constant after a start from rest: 1 - 1/e of the way
    e2 = VelocityEstimator(tau_s=0.3)
    for k in range(7):
        e2.add(k * 0.05, (k * 0.05, 0.0, 0.0))
    assert e2.velocity[0] == pytest.approx(1 - math.exp(-0.3 / 0.3), rel=1e-9)


def test_a_velocity_in_the_message_is_used_as_given():
    e = VelocityEstimator()
    e.add(0.0, (0, 0, 0), (1.0, 2.0, 3.0))
    e.add(0.1, (5, 0, 0), (1.0, 2.0, 3.0))
    assert e.velocity == (1.0, 2.0, 3.0)


def test_a_feed_goes_stale_after_its_timeout():
    t = LpsTarget("127.0.0.1", 0, timeout_s=0.5)
    t.feed(b'{"t": 0, "x": 1, "y": 2, "z": 3}\n')
    now = t.last_rx_mono_s
    assert t.sample(0.0, now + 0.4).position_enu_m == (1.0, 2.0, 3.0)
    assert t.sample(0.0, now + 0.6) is None


def test_a_feed_sample_is_carried_forward_at_its_velocity_by_its_age_on_the_feeds_clock():
    now = [100.0]
    t = MavlinkTarget(link=None, sysid=2, timeout_s=1.0, clock_rate=10.0, clock=lambda: now[0])
    t.on_message(ENC.local_position_ned_encode(1000, 4.0, 3.0, -2.0, 0.5, -1.0, 0.2))  # N 0.5, E -1, down 0.2 m/s
    assert t.sample(0.0, 100.0).position_enu_m == (3.0, 4.0, 2.0)  # just in: as it came
    s = t.sample(0.0, 100.02)  # 0.02 s of wall time at speed-up 10: 0.2 s of the target's
    assert_allclose(s.position_enu_m, (3.0 - 0.2, 4.0 + 0.1, 2.0 - 0.04), atol=1e-9)
    assert s.velocity_enu_m_s == (-1.0, 0.5, -0.2)
    s = t.sample(0.0, 100.09)  # 0.9 s old: carried forward by PREDICT_MAX_S at most
    assert_allclose(s.position_enu_m[0], 3.0 - 1.0 * t.PREDICT_MAX_S, atol=1e-9)


def test_mission_target_runs_on_the_vehicle_clock():
    traj = load_mission("circle")  # the packaged mission, by name
    t = MissionTarget(traj)
    t.start(1000.0)  # vehicle time when tracking began
    assert t.sample(1030.0, 0.0).position_enu_m == traj.at(30.0)[0]


def test_mavlink_target_from_local_position_ned_is_converted_to_enu():
    t = MavlinkTarget(link=None, sysid=2, timeout_s=1.0)
    t.on_message(ENC.local_position_ned_encode(1000, 4.0, 3.0, -2.0, 0.5, 0.0, -0.1))  # 4 m N, 3 m E, 2 m up
    s = t.sample(0.0, t.last_rx_mono_s)
    assert s.position_enu_m == (3.0, 4.0, 2.0) and s.velocity_enu_m_s == (0.0, 0.5, 0.1)


def test_mavlink_target_from_global_position_uses_the_followers_home():
    home = (47.3977420, 8.5455940, 488.0)
    t = MavlinkTarget(link=None, sysid=2, timeout_s=1.0, prefer="GLOBAL_POSITION_INT")
    lat, lon, alt = frames.ned_to_geodetic((10.0, -5.0, -3.0), *home)  # 10 m N, 5 m W, 3 m up
    msg = ENC.global_position_int_encode(2000, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 3000,
                                         100, -50, 0, 0)
    t.on_message(msg)
    assert t.stats["waiting_for_home"] == 1 and t.sample(0.0, 1e12) is None
    t.set_home(*home)
    t.on_message(msg)
    s = t.sample(0.0, t.last_rx_mono_s)
    assert_allclose(s.position_enu_m, (-5.0, 10.0, 3.0), atol=0.02)
    assert_allclose(s.velocity_enu_m_s, (-0.5, 1.0, 0.0), atol=1e-9)


def test_mavlink_target_from_follow_target_without_velocity_estimates_it():
    home = (0.0, 0.0, 0.0)
    t = MavlinkTarget(link=None, sysid=2, timeout_s=1.0, prefer="FOLLOW_TARGET")
    t.set_home(*home)
    for k in range(40):
        lat, lon, alt = frames.ned_to_geodetic((0.0, 0.4 * k * 0.1, -1.0), *home)  # 0.4 m/s east
        t.on_message(ENC.follow_target_encode(k * 100, 1, round(lat * 1e7), round(lon * 1e7), alt, [0, 0, 0],
                                              [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0))
    s = t.sample(0.0, t.last_rx_mono_s)
    # lat/lon travel as 1e-7 degree integers (about 1.1 cm): the finite differences carry that noise
    assert_allclose(s.velocity_enu_m_s, (0.4, 0.0, 0.0), atol=0.03)
    t.on_message(ENC.follow_target_encode(9999, 1, 900000001, 0, 1.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0],
                                          [0, 0, 0], [0, 0, 0], 0))
    assert t.stats["rejected_out_of_range"] == 1  # latitude 90.0000001: not on Earth
    t.on_message(ENC.follow_target_encode(10000, 1, 0, 0, float("nan"), [0, 0, 0], [0, 0, 0], [1, 0, 0, 0],
                                          [0, 0, 0], [0, 0, 0], 0))
    assert t.stats["rejected_non_finite"] == 1


def test_geodetic_round_trip_on_an_asymmetric_offset():
    home = (-35.363261, 149.165230, 584.0)
    ned = (123.4, -56.7, -8.9)
    assert_allclose(frames.geodetic_to_ned(*frames.ned_to_geodetic(ned, *home), *home), ned, atol=1e-6)
    lat, lon, alt = frames.ned_to_geodetic(ned, *home)
    assert lat > home[0] and lon < home[1] and alt == pytest.approx(584.0 + 8.9)  # north, west, above


def test_wall_timeouts_follow_the_speedup_but_never_drop_below_the_floor():
    from apf_gcs.flight.config import WALL_FLOOR_S, wall_timeout_s

    assert wall_timeout_s(2.0, 1.0) == 2.0
    assert wall_timeout_s(20.0, 10.0) == 2.0
    assert wall_timeout_s(2.0, 20.0) == WALL_FLOOR_S  # not 0.1 s
    assert wall_timeout_s(0.2, 1.0) == 0.2  # a short vehicle timeout is kept


def test_row_log_keeps_rows_flat_and_streams_only_new_ones(tmp_path):
    from apf_gcs.flight.rowlog import CsvStream, RowLog

    log = RowLog(("a", "b"))
    log.append([1.0, 2.0])
    log.append([3.0, 4.5])
    assert len(log) == 2 and log.value(-1, "b") == 4.5 and log.value(0, "a") == 1.0
    with pytest.raises(ValueError, match="a row has 2 values, got 3"):
        log.append([1.0, 2.0, 3.0])
    assert log.array(1).tolist() == [[3.0, 4.5]]
    out = CsvStream(tmp_path / "x.csv", log.columns)
    out.append(log)
    assert len(log) == 0  # written rows leave memory
    log.append([5.0, 6.0])
    out.append(log)
    assert out.written == 3 and out.read(2).tolist() == [[1.0, 2.0], [3.0, 4.5], [5.0, 6.0]]
    out.close()
    assert (tmp_path / "x.csv").read_text().splitlines() == ["a,b", "1.0,2.0", "3.0,4.5", "5.0,6.0"]


def lps_feed(**kw):
    return LpsTarget("127.0.0.1", 0, timeout_s=1.0, **kw)


def sample_line(t, x=1.0):
    return f'{{"t": {t}, "x": {x}, "y": 2, "z": 3}}'.encode()


SENDER = ("10.0.0.5", 40000)


def stream(feed, t0, n, now0, sender=SENDER, dt=0.05):
    """n real samples at 20 Hz of both clocks; how many were accepted."""
    before = feed.stats["accepted"]
    for k in range(n):
        feed.feed(sample_line(round(t0 + k * dt, 4)), sender, now0 + k * dt)
    return feed.stats["accepted"] - before


@pytest.mark.parametrize("bad", [b'{"t": 1e308, "x": 1, "y": 2, "z": 3}', sample_line(60 + 10.0),
                                 b"1_000,1,2,3", b"1e3,1,2,3"])
def test_one_future_sample_costs_itself_and_never_locks_the_feed_out(bad):
    f = lps_feed()
    assert stream(f, 10.0, 20, 100.0) == 20
    f.feed(bad, SENDER, 101.0)
    assert stream(f, 11.0, 20, 101.0) == 20  # every real sample after it is taken
    assert f.stats["accepted"] == 40 and sum(v for k, v in f.stats.items() if k.startswith("rejected")) == 1


def test_a_restarted_sender_clock_is_followed_after_a_few_samples():
    f = lps_feed()
    assert stream(f, 5000.0, 20, 100.0) == 20
    got = stream(f, 0.0, 20, 101.0)  # the sender rebooted: its clock starts again at 0
    assert got == 20 - (LpsTarget.RESYNC_AFTER - 1) and f.stats["resyncs"] == 1
    assert f.est.t_s == pytest.approx(0.95)


@pytest.mark.parametrize("line", ['{"t": ' + "9" * 400 + ', "x": 1, "y": 2, "z": 3}', "9" * 4300 + ",1,2,3",
                                  '{"t": 1, "x": NaN, "y": 2, "z": 3}', '{"t": 1, "x": Infinity, "y": 2, "z": 3}',
                                  "1,nan,2,3", "1,inf,2,3", "1,1e999,2,3", "1, 2 ,3,0x10", "[" * 10000,
                                  '{"t": 1, "x": 1e6, "y": 2, "z": 3}'])
def test_huge_and_non_finite_numbers_are_refused_not_raised(line):
    assert parse_lps_line(line) is None
    f = lps_feed()
    f.feed(line.encode())
    assert sum(v for k, v in f.stats.items() if k.startswith("rejected")) == 1 and f.stats["accepted"] == 0


def test_only_the_allowed_sender_is_heard():
    f = lps_feed(allow_from=("10.0.0.5", None))
    assert stream(f, 1.0, 5, 100.0, sender=("10.0.0.6", 40000)) == 0
    assert f.stats["rejected_other_sender"] == 5
    assert stream(f, 1.0, 5, 100.0, sender=("10.0.0.5", 41234)) == 5  # any port of that host


def test_without_a_filter_the_first_sender_is_pinned_until_it_falls_silent():
    f = lps_feed()
    assert stream(f, 1.0, 5, 100.0) == 5
    assert stream(f, 50.0, 5, 100.3, sender=("10.0.0.9", 1)) == 0  # a stranger, while ours speaks
    assert f.stats["rejected_other_sender"] == 5
    assert stream(f, 2.0, 5, 102.0, sender=("10.0.0.9", 1)) == 5  # ours was silent > 1 s: the next one holds
    assert f.stats["sender_changes"] == 1 and f.stats["resyncs"] == 0
