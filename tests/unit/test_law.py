"""The law, equation by equation, against hand-worked values; then properties."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from apf_gcs.core.law import BatchParams, LawParams, VehicleScales, attraction, track, track_batch

SCALES = VehicleScales()
# Drone at (1, 2, 0.5), target at (1.3, 2.4, 1.5): p_R - p_T = (-0.3, -0.4, -1.0),
# |p_R - p_T| = sqrt(1.25), grad U = (-0.6, -0.8, -2.0), |grad U| = 2 sqrt(1.25) = 2.2361.
DRONE, TARGET = (1.0, 2.0, 0.5), (1.3, 2.4, 1.5)


def test_eq_12_13_unsaturated_gradient_points_at_the_target():
    v, saturated, in_dz = attraction(DRONE, TARGET, LawParams(v_max_m_s=3.78))
    assert_allclose(v, (0.6, 0.8, 2.0), atol=1e-12)
    assert not saturated and not in_dz


def test_eq_13_saturates_the_length_at_v_max_keeping_the_direction():
    v, saturated, _ = attraction(DRONE, TARGET, LawParams(v_max_m_s=math.sqrt(1.25)))
    assert_allclose(v, (0.3, 0.4, 1.0), atol=1e-12)  # half of -grad U
    assert saturated


def test_eq_11_gradient_matches_finite_differences_of_the_potential():
    def u(p):  # eq. 11
        return sum((p[i] - TARGET[i]) ** 2 for i in range(3))

    h = 1e-6
    def shifted(i, d):
        return [DRONE[j] + (d if j == i else 0.0) for j in range(3)]

    num = [(u(shifted(i, h)) - u(shifted(i, -h))) / (2 * h) for i in range(3)]
    v, _, _ = attraction(DRONE, TARGET, LawParams(v_max_m_s=100.0))
    assert_allclose(v, [-g for g in num], atol=1e-6)


def test_eqs_14_to_20_hand_worked_case_drone_facing_north():
    # V = (0.6, 0.8, 2.0); V_T = (0.2, -0.1, 0) -> V_C = (0.8, 0.7, 2.0)   (eq. 14)
    # psi = pi/2: V_Cr = (0.7, -0.8, 2.0)                                  (eq. 15)
    # psi_B = atan2(-0.8, 0.7); |V_Cr(x,y)| = sqrt(1.13) -> limited to 1.0  (eq. 16)
    out = track(DRONE, math.pi / 2, TARGET, (0.2, -0.1, 0.0), LawParams(k_vh=0.3), SCALES)
    assert_allclose(out.v_cmd_enu_m_s, (0.8, 0.7, 2.0), atol=1e-12)
    assert_allclose(out.v_cr_flu_m_s, (0.7, -0.8, 2.0), atol=1e-12)
    assert out.bearing_rad == pytest.approx(math.atan2(-0.8, 0.7))
    assert out.horizontal_limited
    n = math.sqrt(1.13)
    assert out.commands.roll == pytest.approx(1.0 / 2.88 * (-0.8 / n))  # eq. 17: < 0, roll right
    assert out.commands.pitch == pytest.approx(1.0 / 3.78 * (0.7 / n))  # eq. 18: > 0, forward
    assert out.commands.vertical == pytest.approx(0.6)  # eq. 19: 0.3 * 2.0
    # eq. 20: course atan2(0.7, 0.8) = 0.7188 rad, heading pi/2: error -0.8520 rad, turn clockwise
    assert out.heading_error_rad == pytest.approx(math.atan2(0.7, 0.8) - math.pi / 2)
    assert out.commands.yaw_rate == pytest.approx((math.atan2(0.7, 0.8) - math.pi / 2) / math.pi)


def test_eq_19_clips_the_vertical_command():
    out = track(DRONE, 0.0, TARGET, (0, 0, 0), LawParams(k_vh=1.0), SCALES)
    assert out.commands.vertical == 1.0  # 1.0 * 2.0 clipped
    below = track(TARGET, 0.0, DRONE, (0, 0, 0), LawParams(k_vh=1.0), SCALES)
    assert below.commands.vertical == -1.0


def test_eq_20_heading_error_wraps_across_pi():
    # heading 3.0 rad, course -3.0 rad: the short way is +0.283 rad, not -6.0
    vc = (math.cos(-3.0), math.sin(-3.0), 0.0)
    out = track((0, 0, 0), 3.0, (0, 0, 0), vc, LawParams(), SCALES)
    assert out.heading_error_rad == pytest.approx(2 * math.pi - 6.0)
    assert out.commands.yaw_rate > 0


def test_velocity_form_carries_the_same_limits():
    out = track(DRONE, math.pi / 2, TARGET, (0.2, -0.1, 0.0), LawParams(k_vh=0.3), SCALES)
    vx, vy, vz = out.velocity.velocity_enu_m_s
    assert math.hypot(vx, vy) == pytest.approx(1.0)  # |V_Cr(x,y)| limit
    assert math.atan2(vy, vx) == pytest.approx(math.atan2(0.7, 0.8))  # V_C's course
    assert vz == pytest.approx(0.6 * SCALES.climb_speed_m_s)
    assert out.velocity.yaw_rate_enu_rad_s == pytest.approx(out.commands.yaw_rate * SCALES.yaw_rate_rad_s)


def test_min_course_speed_stops_yawing_on_a_vanishing_course():
    still = track((0, 0, 1), 1.0, (0.001, 0.0, 1.0), (0, 0, 0), LawParams(min_course_speed_m_s=0.05), SCALES)
    assert still.commands.yaw_rate == 0.0
    paper = track((0, 0, 1), 1.0, (0.001, 0.0, 1.0), (0, 0, 0), LawParams(), SCALES)
    assert paper.commands.yaw_rate < 0  # the paper's law turns to face the target (course 0)


@pytest.mark.parametrize("bad", [{"v_max_m_s": -1}, {"k_yaw": math.nan}, {"v_max_m_s": math.inf}, {"k_vh": "1"}])
def test_bad_parameters_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        LawParams(**bad)


# --- properties ------------------------------------------------------------------

coord = st.floats(-50, 50, allow_nan=False)
vec = st.tuples(coord, coord, coord)
speed = st.tuples(*[st.floats(-3, 3, allow_nan=False)] * 3)
yaw = st.floats(-20, 20, allow_nan=False)
params = st.builds(
    LawParams,
    v_max_m_s=st.floats(0, 5),
    dead_zone_m=st.one_of(st.just(0.0), st.just(math.inf), st.floats(0, 3)),
    k_yaw=st.floats(0, 3),
    k_vh=st.floats(0, 3),
    vcr_limit_m_s=st.floats(0, 5),
)


@settings(max_examples=300, deadline=None)
@given(vec, yaw, vec, speed, params)
def test_v_never_exceeds_v_max_and_commands_stay_in_unit_range(p, psi, t, vt, lp):
    out = track(p, psi, t, vt, lp, SCALES)
    assert math.sqrt(sum(x * x for x in out.v_grad_enu_m_s)) <= lp.v_max_m_s * (1 + 1e-12) + 1e-12
    assert all(-1.0 <= c <= 1.0 for c in out.commands.as_tuple())
    assert -math.pi <= out.heading_error_rad < math.pi


@settings(max_examples=300, deadline=None)
@given(vec, yaw, vec, speed, st.floats(0.01, 10))
def test_dead_zone_zeroes_v_inside_and_changes_nothing_outside(p, psi, t, vt, radius):
    with_dz = track(p, psi, t, vt, LawParams(dead_zone_m=radius), SCALES)
    without = track(p, psi, t, vt, LawParams(), SCALES)
    if math.dist(p, t) < radius:
        assert with_dz.in_dead_zone and with_dz.v_grad_enu_m_s == (0.0, 0.0, 0.0)
        assert with_dz.v_cmd_enu_m_s == tuple(vt)  # V_C = V_T
    else:
        assert not with_dz.in_dead_zone and with_dz == without


@settings(max_examples=300, deadline=None)
@given(vec, yaw, vec, speed)
def test_infinite_dead_zone_is_exactly_v_max_zero(p, psi, t, vt):
    a = track(p, psi, t, vt, LawParams(dead_zone_m=math.inf), SCALES)
    b = track(p, psi, t, vt, LawParams(v_max_m_s=0.0), SCALES)
    assert a.commands == b.commands and a.velocity == b.velocity and a.v_cmd_enu_m_s == b.v_cmd_enu_m_s


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(vec, yaw, vec, speed, params), min_size=1, max_size=8))
# found by Hypothesis: the target straight above, the target's velocity -0.0 east. The scalar law's V was -0.0 east
# too, so that V_T + V stayed -0.0 and atan2 of the zero course gave pi (a full yaw command) where the batch gave 0
@example([((0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 1.0), (-0.0, 0.0, 0.0),
           LawParams(v_max_m_s=1.0, dead_zone_m=0.0, k_yaw=1.0, k_vh=0.0, vcr_limit_m_s=0.0))])
def test_batch_law_equals_scalar_law(cases):
    p = np.array([c[0] for c in cases])
    psi = np.array([c[1] for c in cases])
    t = np.array([c[2] for c in cases])
    vt = np.array([c[3] for c in cases])
    got = track_batch(p, psi, t, vt, BatchParams.stack([c[4] for c in cases]), SCALES)
    want = np.array([track(*c[:4], c[4], SCALES).commands.as_tuple() for c in cases])
    assert_allclose(got, want, atol=1e-9)
