"""apf-sim without GPS (sim/extnav.py), in-process: its estimate is only what
external navigation brings, carried forward at the vehicle's velocity; the
ArduCopter face needs an origin first; garbage is counted, never a position;
a feed that stops in the air is its EKF failsafe (LAND)."""

import math

import pytest

from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.simclient import Wire
from apf_sim.bridge import Bridge
from apf_sim.px4 import PX4Bridge
from apf_sim.vehicle import Landed, Mode, Vehicle


def bridge(cls=Bridge) -> tuple[Bridge, Vehicle, Wire]:
    v = Vehicle(dt_s=0.01)
    v.params["SIM_GPS_ENABLE"].value = 0.0
    b = cls(v, "udpout:127.0.0.1:9")
    wire = Wire()
    b.mav = mavlink.MAVLink(wire, srcSystem=1, srcComponent=1)
    return b, v, wire


def vpe(x, y, z):
    return mavlink.MAVLink_vision_position_estimate_message(1, x, y, z, 0.0, 0.0, 0.0, [math.nan] + [0.0] * 20, 0)


def origin():
    return mavlink.MAVLink_set_gps_global_origin_message(1, -353632610, 1491652300, 584000, 0)


def test_that_without_gps_the_estimate_is_the_forwarded_sample_only_after_an_origin():
    b, v, wire = bridge()
    v.t_s = 50.0  # past the boot and the GPS EKF's time (SIM_BOOT_S + SIM_EKF_S)
    assert not v.ekf_ok
    b.handle(vpe(2.0, 1.0, -0.5))  # north 2, east 1, up 0.5
    assert not v.ekf_ok  # ArduCopter: no local position before an origin
    b.handle(origin())
    assert v.ekf_ok and v.noisy_position_enu_m() == pytest.approx((1.0, 2.0, 0.5))
    assert [m.get_type() for m in wire.frames] == ["STATUSTEXT", "GPS_GLOBAL_ORIGIN"]
    v.t_s += 0.5  # dead-reckoned at the vehicle's velocity (still: the same place), and still fresh
    assert v.ekf_ok and v.noisy_position_enu_m() == pytest.approx((1.0, 2.0, 0.5))
    v.t_s += v.p("SIM_EXTNAV_LOSS_S")
    assert not v.ekf_ok


def test_that_px4s_face_needs_no_origin_and_takes_odometry_in_local_ned_only():
    b, v, _ = bridge(PX4Bridge)
    v.t_s = 50.0
    odo = mavlink.MAVLink_odometry_message(0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, 3.0, -1.0, -2.0,
                                           [math.nan] * 4, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan,
                                           [math.nan] * 21, [math.nan] * 21, 0, mavlink.MAV_ESTIMATOR_TYPE_VISION, 0)
    b.handle(odo)
    assert v.ekf_ok and v.noisy_position_enu_m() == pytest.approx((-1.0, 3.0, 2.0))
    enu = mavlink.MAVLink_odometry_message(0, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_LOCAL_NED, 9.0, 9.0, 9.0,
                                           [math.nan] * 4, 0, 0, 0, 0, 0, 0, [math.nan] * 21, [math.nan] * 21, 0, 1, 0)
    b.handle(enu)
    assert b.stats["extnav_unsupported_frame"] == 1 and v.noisy_position_enu_m() == pytest.approx((-1.0, 3.0, 2.0))


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (1e9, 0.0, 0.0)])
def test_that_a_non_finite_or_absurd_sample_is_counted_and_never_a_position(bad):
    b, v, _ = bridge()
    v.t_s = 50.0
    b.handle(origin())
    b.handle(vpe(*bad))
    assert b.stats["extnav_rejected"] == 1 and not v.ekf_ok


def test_that_an_origin_out_of_range_is_refused():
    b, v, _ = bridge()
    b.handle(mavlink.MAVLink_set_gps_global_origin_message(1, 950000000, 0, 0, 0))
    assert b.stats["extnav_rejected_origin"] == 1 and b.extnav.origin is None


def test_that_a_feed_that_stops_in_the_air_is_the_ekf_failsafe_land():
    b, v, _ = bridge()
    v.t_s = 50.0
    b.handle(origin())
    b.handle(vpe(0.0, 0.0, -2.0))
    v.mode, v.armed, v.landed = Mode.GUIDED, True, Landed.IN_AIR
    assert b.extnav.check() is None  # fresh
    v.t_s += v.p("SIM_EXTNAV_LOSS_S") + 0.01
    assert b.extnav.check() == "EKF Failsafe: changed to LAND Mode" and v.mode is Mode.LAND
    assert b.extnav.check() is None  # once
