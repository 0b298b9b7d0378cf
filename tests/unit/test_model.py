"""The AR Drone 2.0 model: steady states derived from the model itself, exact
discretisation, signs, ground contact."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from apf_gcs.core.models.ardrone import PSI, U, V, ArDroneModel, ModelParams, continuous_matrices, zoh


def steady(cmd, seconds=40.0, dt=0.01):
    m = ArDroneModel(dt, ModelParams(ground=False))
    s = m.initial(1, (0, 0, 10))
    c = np.array([cmd], float)
    s = m.advance(s, c, int(seconds / dt))
    return m, s


def test_dc_gains_from_the_state_space_match_the_identified_figures():
    a, b, c_w, d_w = continuous_matrices(ModelParams())
    # steady state of the tilt-and-speed blocks: x = -A^-1 B u over the stable part
    stable = [0, 1, 2, 3, 4, 5, 7]
    x = -np.linalg.solve(a[np.ix_(stable, stable)], b[stable])
    assert x[2, 1] == pytest.approx(3.778, abs=5e-4)  # forward speed per pitch command
    assert x[5, 0] == pytest.approx(2.885, abs=5e-4)  # lateral speed per roll command
    assert (c_w[stable] @ x + d_w)[3] == pytest.approx(0.885, abs=5e-4)  # climb rate per vertical command


@pytest.mark.parametrize(("cmd", "what", "value"), [
    ((0, 1, 0, 0), "forward", 3.778),
    ((1, 0, 0, 0), "left", 2.885),
    ((0, 0, 0, 1), "climb", 0.885),
])
def test_step_responses_settle_at_the_identified_speeds(cmd, what, value):
    _, s = steady(cmd)
    got = {"forward": s.lin[0, U], "left": s.lin[0, V], "climb": s.w_m_s[0]}[what]
    assert got == pytest.approx(value, abs=1e-3)


def test_full_yaw_command_turns_at_about_1_265_rad_s():
    m, s = steady((0, 0, 1, 0), seconds=2.0)
    s2 = m.advance(s, np.array([[0, 0, 1, 0.0]]), 100)
    assert (s2.lin[0, PSI] - s.lin[0, PSI]) / 1.0 == pytest.approx(1.265, abs=1e-3)


def test_kit_yaw_pole_is_available_and_decays():
    m = ArDroneModel(0.01, ModelParams(yaw_pole_rad_s=0.005879))
    s = m.initial(1, (0, 0, 1), yaw_enu_rad=1.0)
    s = m.advance(s, np.zeros((1, 4)), 1000)
    assert s.lin[0, PSI] == pytest.approx(math.exp(-0.05879), rel=1e-9)


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.065])
def test_that_the_discretised_climb_matches_its_transfer_function_in_closed_form(dt):
    # the vertical channel, (0.152649 s + 5.152912) / (s + 5.81998), held at a unit command: its step
    # response is w(t) = K (1 - exp(-p t)) + 0.152649 exp(-p t), K = 5.152912 / 5.81998 (scipy does
    # the discretisation; this pins the model's matrices and the hold against the formula)
    m = ArDroneModel(dt, ModelParams(ground=False))
    s = m.initial(1)
    k, p = 5.152912 / 5.81998, 5.81998
    for n in (1, 10, 50):
        s = m.initial(1)
        s = m.advance(s, np.array([[0.0, 0.0, 0.0, 1.0]]), n)
        t = n * dt
        climb = (s.velocity_enu_m_s[0, 2])
        assert climb == pytest.approx(k * (1 - math.exp(-p * t)) + 0.152649 * math.exp(-p * t), rel=1e-9)


def test_zero_order_hold_is_exact_whatever_the_step():
    a, b, _, _ = continuous_matrices(ModelParams())
    u = np.array([0.3, -0.7, 0.2, 0.5])
    x = {}
    for dt in (0.001, 0.01, 0.1, 1.0):
        ad, bd = zoh(a, b, dt)
        xi = np.zeros(9)
        for _ in range(round(1.0 / dt)):
            xi = ad @ xi + bd @ u
        x[dt] = xi
    for dt in (0.001, 0.01, 0.1):
        assert_allclose(x[dt], x[1.0], atol=1e-10)


def test_advance_equals_repeated_steps_with_ground_contact():
    m = ArDroneModel(0.01)
    rng = np.random.default_rng(7)
    s1 = s2 = m.initial(4, (0, 0, 0.3))
    for _ in range(60):
        c = rng.uniform(-1, 1, (4, 4))
        s1 = m.advance(s1, c, 5)
        for _ in range(5):
            s2 = m.step(s2, c)
    assert_allclose(s1.lin, s2.lin, atol=1e-12)
    assert_allclose(s1.xy_enu_m, s2.xy_enu_m, atol=1e-12)


@pytest.mark.parametrize(("yaw", "cmd", "direction"), [
    (math.pi / 2, (0, 1, 0, 0), (0, 1)),    # facing north, pitch forward: goes north
    (math.pi / 2, (1, 0, 0, 0), (-1, 0)),   # facing north, roll > 0: goes left = west
    (0.0, (-1, 0, 0, 0), (0, -1)),          # facing east, roll < 0: goes right = south
])
def test_commands_move_the_drone_the_way_the_law_expects(yaw, cmd, direction):
    m = ArDroneModel(0.01)
    s = m.advance(m.initial(1, (0, 0, 1), yaw), np.array([cmd], float), 300)
    d = s.xy_enu_m[0] / np.linalg.norm(s.xy_enu_m[0])
    assert_allclose(d, direction, atol=1e-9)


def test_positive_yaw_command_turns_counter_clockwise():
    m = ArDroneModel(0.01)
    s = m.advance(m.initial(1, (0, 0, 1)), np.array([[0, 0, 0.5, 0]]), 100)
    assert s.yaw_enu_rad[0] > 0.5


def test_the_ground_stops_a_descent_at_zero():
    m = ArDroneModel(0.01)
    s = m.advance(m.initial(1, (0, 0, 0.2)), np.array([[0, 0, 0, -1.0]]), 300)
    assert s.position_enu_m[0, 2] == 0.0
    assert s.w_m_s[0] >= 0.0


def test_wind_drifts_a_hovering_drone_downwind():
    m = ArDroneModel(0.01)
    s = m.advance(m.initial(1, (0, 0, 1)), np.zeros((1, 4)), 100, wind_enu_m_s=np.array([0.5, -0.2, 0.0]))
    assert_allclose(s.xy_enu_m[0], (0.5 - 0.5 * 0.01 * 0.5, -0.2 + 0.5 * 0.01 * 0.2), atol=1e-9)
