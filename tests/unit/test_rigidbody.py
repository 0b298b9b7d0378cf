"""The rigid-body multirotor (the paper's eqs. 1-10 with an attitude
controller): hover, signs on an asymmetric heading, a held tilt that
accelerates, and the two attitude stages flown on it offline."""

from __future__ import annotations

import math

import pytest

from apf_gcs.core.mission import find_mission, load_mission
from apf_gcs.tools.offline import simulate
from apf_gcs.core.models.rigidbody import Demand, RigidBodyModel

NORTH = math.pi / 2


def fly(demand: Demand, seconds: float, start=(0.0, 0.0, 2.0), yaw=NORTH):
    model = RigidBodyModel(0.01)
    s = model.initial(start, yaw)
    for _ in range(int(round(seconds / 0.01))):
        s = model.step(s, demand)
    return s


def test_that_it_hovers_on_a_level_demand():
    s = fly(Demand(0.0, 0.0, 0.0, 0.0), 5.0)
    assert s.position_enu_m == pytest.approx((0.0, 0.0, 2.0), abs=0.01)
    assert s.thrust_n == pytest.approx(1.5 * 9.80665, rel=0.01)  # the weight


def test_that_facing_north_a_forward_pitch_flies_north_and_a_left_roll_flies_west():
    fwd = fly(Demand(0.0, math.radians(5), 0.0, 0.0), 2.0)
    assert fwd.velocity_enu_m_s[1] > 1.0 and abs(fwd.velocity_enu_m_s[0]) < 0.02
    assert fwd.tilt_flu_rad[1] == pytest.approx(math.radians(5), abs=1e-3)
    left = fly(Demand(math.radians(5), 0.0, 0.0, 0.0), 2.0)
    assert left.velocity_enu_m_s[0] < -1.0 and abs(left.velocity_enu_m_s[1]) < 0.02
    up = fly(Demand(0.0, 0.0, 0.0, 0.5), 3.0)
    assert up.velocity_enu_m_s[2] == pytest.approx(0.5, abs=0.02)
    turn = fly(Demand(0.0, 0.0, 0.3, 0.0), 3.0)
    assert turn.yaw_enu_rad - NORTH == pytest.approx(0.9, abs=0.05)  # counter-clockwise, ENU


def test_that_a_held_tilt_accelerates_it_unlike_the_ar_drone():
    # eq. 2 with little drag: 10 deg forward is g tan(10 deg) = 1.7 m/s^2, less the drag k_d v / m
    s3, s6 = fly(Demand(0.0, math.radians(10), 0.0, 0.0), 3.0), fly(Demand(0.0, math.radians(10), 0.0, 0.0), 6.0)
    # (toward k_d's terminal speed, g tan(10 deg) m / k_d = 8.6 m/s; the AR Drone settles at 1.6 m/s)
    assert s3.velocity_enu_m_s[1] > 3.5 and s6.velocity_enu_m_s[1] > s3.velocity_enu_m_s[1] + 2.0


def test_that_it_rests_on_the_ground_until_the_thrust_lifts_it():
    s = fly(Demand(0.0, 0.0, 0.0, -1.0), 2.0, start=(0.0, 0.0, 0.0))
    assert s.position_enu_m[2] == 0.0 and s.velocity_enu_m_s == (0.0, 0.0, 0.0)
    assert fly(Demand(0.0, 0.0, 0.0, 1.0), 2.0, start=(0.0, 0.0, 0.0)).position_enu_m[2] > 1.0


@pytest.mark.parametrize("mission", ["circle", "rectangle"])
def test_that_the_multirotor_stage_flies_the_rigid_body_and_the_papers_mapping_does_not(mission):
    traj = load_mission(find_mission(mission))
    multirotor = simulate(traj, output="attitude", model="rigid-body").metrics
    ardrone = simulate(traj, output="attitude", model="rigid-body", airframe="ardrone").metrics
    velocity = simulate(traj, output="velocity", model="rigid-body").metrics
    assert multirotor.rms_error_m < 0.15 and multirotor.rms_error_m < 0.25 * ardrone.rms_error_m
    assert multirotor.rms_error_m <= velocity.rms_error_m  # V_C fed forward beats a velocity autopilot's loop


def test_that_the_ar_drone_model_takes_no_multirotor_stage():
    with pytest.raises(ValueError, match="rigid-body"):
        simulate(load_mission(find_mission("circle")), airframe="multirotor")
