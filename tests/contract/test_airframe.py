"""The multirotor output stage: signs on asymmetric cases, limits, thrust per
autopilot, and the stage in the flight machine."""

from __future__ import annotations

import math

import pytest

from apf_gcs.core.airframe import G_M_S2, MultirotorParams, MultirotorStage, VelocityBlend
from apf_gcs.core.errors import ConfigError
from apf_gcs.flight.machine import Flight, SendAttitude
from apf_gcs.core.frames import quaternion_to_euler
from apf_gcs.testing.fakevehicle import FakeVehicle, StillTarget, config, fly

NORTH = math.pi / 2  # ENU yaw of a drone facing north
NO_FF = MultirotorParams(feed_forward=False, k_vi_1_s2=0.0)


def step(stage, vc, v=(0.0, 0.0, 0.0), yaw=NORTH, rate=0.0, t=0.0):
    return stage.step(t, vc, v, yaw, rate)


def test_that_facing_north_an_eastward_demand_rolls_right_and_a_northward_one_pitches_nose_down():
    east = step(MultirotorStage(NO_FF), (0.3, 0.0, 0.0))
    assert east.roll_rad > 0.05 and abs(east.pitch_rad) < 1e-12  # MAVLink roll: right side down, flies right
    north = step(MultirotorStage(NO_FF), (0.0, 0.3, 0.0))
    assert north.pitch_rad < -0.05 and abs(north.roll_rad) < 1e-12  # MAVLink pitch: nose up; down flies forward
    # the size: a = K_v * dv through gravity
    assert math.tan(-north.pitch_rad) == pytest.approx(NO_FF.k_v_1_s * 0.3 / G_M_S2)


def test_that_the_tilt_is_limited_and_the_quaternion_carries_the_absolute_yaw_advanced_by_the_rate():
    stage = MultirotorStage(NO_FF, period_s=0.05)
    sp = step(stage, (30.0, -20.0, 0.0), yaw=0.3, rate=0.4)
    roll, pitch, yaw = quaternion_to_euler(sp.q_wxyz)
    tilt = math.degrees(math.atan(math.hypot(math.tan(roll), math.tan(pitch))))
    assert tilt == pytest.approx(20.0, abs=0.3)
    # ENU yaw 0.3 + 0.4 rad/s x 0.05 s, as NED yaw (clockwise from north); the rate as NED's feed-forward
    assert yaw == pytest.approx(math.pi / 2 - 0.32) and sp.yaw_rate_rad_s == pytest.approx(-0.4)


def test_that_the_wanted_acceleration_is_fed_forward():
    stage = MultirotorStage(MultirotorParams(k_vi_1_s2=0.0, ff_filter_s=0.0))
    step(stage, (0.0, 0.0, 0.0), t=0.0)
    sp = step(stage, (0.0, 0.1, 0.0), v=(0.0, 0.1, 0.0), t=0.05)  # no velocity error, V_C rising 2 m/s^2
    assert math.tan(-sp.pitch_rad) == pytest.approx(2.0 / G_M_S2)


def test_that_the_integral_removes_a_steady_shortfall_within_its_bound():
    stage = MultirotorStage(MultirotorParams(feed_forward=False, k_v_1_s=0.0, k_vi_1_s2=1.0))
    sps = [step(stage, (0.0, 0.5, 0.0), v=(0.0, 0.3, 0.0), t=0.05 * k) for k in range(400)]
    a_max = G_M_S2 * math.tan(math.radians(20.0))
    assert math.tan(-sps[10].pitch_rad) * G_M_S2 == pytest.approx(0.2 * 0.5, rel=0.01)  # 0.2 m/s for 0.5 s
    assert math.tan(-sps[-1].pitch_rad) * G_M_S2 == pytest.approx(0.5 * a_max)  # held at half the limit


def test_thrust_is_a_climb_rate_on_ardupilot_and_collective_about_hover_on_px4():
    climb = MultirotorStage(MultirotorParams(climb_up_m_s=2.5, climb_down_m_s=1.5), "climb-rate")
    assert step(climb, (0.0, 0.0, 0.5)).thrust == pytest.approx(0.6)  # as measured on ArduCopter SITL
    assert step(climb, (0.0, 0.0, -0.3)).thrust == pytest.approx(0.4)
    assert step(climb, (0.0, 0.0, 0.0)).thrust == 0.5
    px4 = MultirotorStage(MultirotorParams(hover_thrust=0.5), "collective")
    assert step(px4, (0.0, 0.0, 0.0)).thrust == pytest.approx(0.5)
    up = step(MultirotorStage(MultirotorParams(hover_thrust=0.5), "collective"), (0.0, 0.0, 1.0)).thrust
    assert up == pytest.approx(0.5 * (1 + 2.0 / G_M_S2))  # K_vz 2/s x 1 m/s
    for k in range(200):  # a steady sink at zero demand: the hover estimate rises
        step(px4, (0.0, 0.0, 0.0), v=(0.0, 0.0, -0.2), t=0.05 * k)
    assert px4.hover > 0.5


@pytest.mark.parametrize("bad", [dict(tilt_max_deg=60.0), dict(k_v_1_s=-1.0), dict(hover_thrust=1.0),
                                 dict(k_vi_1_s2=math.nan)])
def test_bad_stage_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        MultirotorParams(**bad)


def test_that_px4_flies_attitude_output_as_a_multirotor_and_refuses_the_ardrone_stage():
    v = FakeVehicle("px4")
    f = fly(Flight(config(output="attitude", takeoff_alt_m=2.0), StillTarget((0.5, 0.5, 2.0))), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.cfg.airframe_for == "multirotor", f.outcome
    assert f.stream.last_error_m < 0.05  # the loop closed on the fake's drag-free dynamics: it reached the target
    thrusts = [a.thrust for _, a in v.sent if isinstance(a, SendAttitude)]
    assert thrusts and all(0.05 <= x <= 0.95 for x in thrusts)
    f = fly(Flight(config(output="attitude", airframe="ardrone"), StillTarget((0.5, 0.5, 1.0))),
            FakeVehicle("px4"), speedup=10)
    assert isinstance(f.outcome.error, ConfigError) and "--airframe ardrone" in str(f.outcome.error)


def test_that_the_bundled_ar_drone_gets_the_papers_stage_and_any_other_vehicle_the_multirotors():
    assert Flight(config(output="attitude", bundled_sim=True), StillTarget((0, 0, 1))).cfg.airframe_for == "ardrone"
    assert Flight(config(output="attitude"), StillTarget((0, 0, 1))).cfg.airframe_for == "multirotor"


def test_the_blend_takes_a_reported_velocitys_drift_from_the_position_rate_out():
    blend = VelocityBlend(0.3)
    true_v, drift = (0.7, -0.4, 0.1), (0.25, 0.15, -0.1)  # ENU; each axis differs
    out = []
    for k in range(200):  # 10 s at 20 Hz
        t = 0.05 * k
        out.append(blend.add(t, tuple(v * t for v in true_v), tuple(v + d for v, d in zip(true_v, drift, strict=True))))
    assert out[0] == pytest.approx(tuple(v + d for v, d in zip(true_v, drift, strict=True)))  # nothing to compare yet
    assert out[-1] == pytest.approx(true_v, abs=1e-9)  # the position's rate, at any drift
    assert blend.drift_enu_m_s == pytest.approx(tuple(-d for d in drift), abs=1e-9)
    # after 0.3 s (one tau) about 1 - 1/e of the drift is out; not at once
    assert 0.5 < (out[6][0] - out[0][0]) / -drift[0] < 0.75


def test_the_blend_passes_consistent_reports_through_and_bounds_a_position_reset():
    blend = VelocityBlend(0.3)
    for k in range(40):  # accelerating east at 1 m/s^2: the trapezoid is exact
        t = 0.05 * k
        assert blend.add(t, (0.5 * t * t, 2.0, 1.0), (t, 0.0, 0.0)) == pytest.approx((t, 0.0, 0.0), abs=1e-9)
    t = 0.05 * 40
    jumped = blend.add(t, (0.5 * t * t - 3.0, 2.0, 1.0), (t, 0.0, 0.0))  # an estimator reset: 3 m in 0.05 s
    k = 0.05 / (0.3 + 0.05)
    assert jumped[0] == pytest.approx(t - k * 1.0)  # a kick of at most max_step (1 m/s), filtered
    assert VelocityBlend(0.0).add(1.0, (5.0, 0.0, 0.0), (0.3, 0.0, 0.0)) == (0.3, 0.0, 0.0)  # off


def test_the_blend_starts_again_after_a_gap_and_refuses_a_bad_time_constant():
    blend = VelocityBlend(0.3)
    for k in range(40):
        blend.add(0.05 * k, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0))  # reports 0.5 m/s, standing still
    assert blend.drift_enu_m_s[0] < -0.4
    assert blend.add(5.0, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0)) == (0.5, 0.0, 0.0)  # 3 s later: from zero
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError):
            VelocityBlend(bad)


@pytest.mark.parametrize("blend_s", [0.3, 0.0])
def test_that_a_px4_whose_velocity_drifts_off_its_position_still_reaches_the_target(blend_s):
    # the reported velocity is 0.3 m/s east and 0.2 m/s south of the truth: a loop closed on it holds
    # the vehicle off the target by about drift / 2 (the law's gradient gain); the blend takes it out
    v = FakeVehicle("px4")
    v.velocity_bias_enu = (0.3, -0.2, 0.0)
    f = fly(Flight(config(output="attitude", takeoff_alt_m=2.0, velocity_blend_s=blend_s),
                   StillTarget((0.5, 0.5, 2.0))), v, speedup=10)
    assert f.outcome.exit_code == 0, f.outcome
    off = math.dist(v.pos[:2], (0.5, 0.5))
    if blend_s:
        assert off < 0.05, off
    else:
        assert off > 0.1, off  # what the blend is for
