"""Every conversion on an asymmetric case: a target north-east and above, a
drone facing east."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from apf_gcs.core import frames

TARGET_ENU = (3.0, 4.0, 2.0)  # 3 m east, 4 m north, 2 m up


def test_enu_to_ned_swaps_east_north_and_flips_up():
    assert frames.enu_to_ned(TARGET_ENU) == (4.0, 3.0, -2.0)
    assert frames.ned_to_enu((4.0, 3.0, -2.0)) == TARGET_ENU


def test_yaw_facing_east_is_zero_in_enu_and_ninety_degrees_in_ned():
    assert frames.yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)
    assert frames.yaw_ned_to_enu(math.pi / 2) == pytest.approx(0.0)
    # facing north-east-by-north (ENU 60 deg) is NED 30 deg
    assert frames.yaw_enu_to_ned(math.radians(60)) == pytest.approx(math.radians(30))


def test_counter_clockwise_yaw_rate_is_negative_in_ned():
    assert frames.yaw_rate_enu_to_ned(0.3) == -0.3
    assert frames.yaw_rate_ned_to_enu(-0.3) == 0.3


def test_a_drone_facing_east_sees_the_north_east_target_ahead_and_to_its_left():
    f, l, u = frames.world_enu_to_body_flu(TARGET_ENU, 0.0)
    assert (f, l, u) == (3.0, 4.0, 2.0)
    assert frames.flu_to_frd((f, l, u)) == (3.0, -4.0, -2.0)  # left is -right, up is -down
    f, l, u = frames.world_enu_to_body_flu(TARGET_ENU, math.pi / 2)  # facing north
    assert_allclose((f, l, u), (4.0, -3.0, 2.0), atol=1e-12)  # ahead, and to the right


def test_tilt_that_flies_left_and_forward_is_negative_mavlink_roll_and_pitch():
    assert frames.tilt_flu_to_mavlink(0.1, 0.2) == (-0.1, -0.2)
    assert frames.tilt_mavlink_to_flu(-0.1, -0.2) == (0.1, 0.2)


def test_quaternion_of_a_pure_yaw_east_in_ned():
    q = frames.euler_to_quaternion(0.0, 0.0, math.pi / 2)
    assert_allclose(q, (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)), atol=1e-12)


angle = st.floats(-3.1, 3.1)


@given(angle, st.floats(-1.5, 1.5), angle)
def test_euler_quaternion_round_trip(r, p, y):
    q = frames.euler_to_quaternion(r, p, y)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    assert_allclose(frames.quaternion_to_euler(q), (r, p, y), atol=1e-9)


@given(st.tuples(*[st.floats(-100, 100)] * 3), st.floats(-10, 10))
def test_round_trips(v, yaw):
    assert frames.ned_to_enu(frames.enu_to_ned(v)) == v
    assert frames.frd_to_flu(frames.flu_to_frd(v)) == v
    assert_allclose(frames.body_flu_to_world_enu(frames.world_enu_to_body_flu(v, yaw), yaw), v, atol=1e-9)
    assert frames.yaw_ned_to_enu(frames.yaw_enu_to_ned(yaw)) == pytest.approx(frames.wrap_pi(yaw), abs=1e-9) or \
        abs(abs(frames.yaw_ned_to_enu(frames.yaw_enu_to_ned(yaw)) - frames.wrap_pi(yaw)) - 2 * math.pi) < 1e-9


@pytest.mark.parametrize(("roll", "pitch", "yaw"), [(0.1, -0.2, 2.5), (-0.3, 0.25, -1.0), (0.0, 0.4, 3.0)])
def test_quaternions_agree_with_scipy_and_pymavlink(roll, pitch, yaw):
    """Independent checks of the attitude convention (body FRD in NED, Z-Y-X, scalar first)."""
    from pymavlink.quaternion import Quaternion
    from scipy.spatial.transform import Rotation

    q = np.array(frames.euler_to_quaternion(roll, pitch, yaw))
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat(scalar_first=True)
    assert np.allclose(q, ref) or np.allclose(q, -ref)
    pm = np.array(Quaternion([roll, pitch, yaw]).q)
    assert np.allclose(q, pm) or np.allclose(q, -pm)
    assert np.allclose(frames.quaternion_to_euler(tuple(ref)), (roll, pitch, yaw))
    # a nose-up pitch in FRD/NED points the body's x axis up (negative down): MAVLink's sign
    x_axis_ned = Rotation.from_quat(q, scalar_first=True).apply([1.0, 0.0, 0.0])
    assert np.sign(x_axis_ned[2]) == -np.sign(pitch) or pitch == 0.0


def test_mavlinks_attitude_as_the_body_flu_quaternion_in_enu_on_asymmetric_cases():
    rot = frames._rotate
    # facing east (NED yaw 90 deg), nose up 0.3 rad: the nose points east and up, the left side north
    q = frames.attitude_ned_frd_to_enu_flu(0.0, 0.3, math.pi / 2)
    assert_allclose(rot(q, (1.0, 0.0, 0.0)), (math.cos(0.3), 0.0, math.sin(0.3)), atol=1e-12)
    assert_allclose(rot(q, (0.0, 1.0, 0.0)), (0.0, 1.0, 0.0), atol=1e-12)
    # facing north, right side down 0.2 rad: the left side points west and up, the nose north
    q = frames.attitude_ned_frd_to_enu_flu(0.2, 0.0, 0.0)
    assert_allclose(rot(q, (0.0, 1.0, 0.0)), (-math.cos(0.2), 0.0, math.sin(0.2)), atol=1e-12)
    assert_allclose(rot(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), atol=1e-12)
    # any attitude: each body axis, FLU in ENU, is the FRD axis in NED converted
    r, p, y = 0.1, -0.25, 2.0
    q, q_ned = frames.attitude_ned_frd_to_enu_flu(r, p, y), frames.euler_to_quaternion(r, p, y)
    for v in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        assert_allclose(rot(q, v), frames.ned_to_enu(rot(q_ned, frames.flu_to_frd(v))), atol=1e-12)
    assert abs(sum(c * c for c in q) - 1.0) < 1e-12
