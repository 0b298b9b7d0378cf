"""The envelope's rules as pure verdicts (core/envelope.py), and the defaults a
flight chooses for its law and output."""

from __future__ import annotations

import math

import pytest

from apf_gcs.core import options
from apf_gcs.core.envelope import BatteryRule, DivergenceWatchdog, VehicleFence, WatchdogParams
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.fence import Fence, stoppable_m_s, stopping_m
from apf_gcs.tools.config import FlyOptions

# home at (3, -2), 20 m radius, 2..30 m up: an asymmetric cylinder
FENCE = VehicleFence(Fence(3.0, -2.0, 20.0, 2.0, 30.0), margin_m=1.0, react_s=0.5, brake_m_s2=2.5)


def test_that_stoppable_speed_is_the_inverse_of_the_stopping_distance():
    for v in (0.0, 0.4, 3.0, 11.0):
        assert stoppable_m_s(stopping_m(v)) == pytest.approx(v)
    assert stoppable_m_s(-1.0) == 0.0 and stopping_m(-2.0) == 0.0


def test_that_inside_and_slow_is_no_breach_and_beyond_the_margin_is_one():
    assert FENCE.check((3.0 + 19.0, -2.0, 10.0), (0.5, 0.0, 0.0)) is None  # 1 m from the wall at 0.5 m/s
    b = FENCE.check((3.0, -2.0 - 21.5, 10.0), (0.0, 0.0, 0.0))  # 1.5 m out, to the south
    assert b is not None and (b.where, b.predicted) == ("radius", False) and b.out_m == pytest.approx(1.5)
    assert "21.5 m from home, the fence is 20 m" in b.text


def test_that_the_stopping_point_predicts_a_breach_in_the_direction_of_flight_only():
    # 3 m from the wall: 4 m/s outward stops 4 * 0.5 + 16 / 5 = 5.2 m on, 2.2 m beyond (> the 1 m margin)
    p = (3.0 + 17.0 * math.cos(0.6), -2.0 + 17.0 * math.sin(0.6), 10.0)
    out = (4.0 * math.cos(0.6), 4.0 * math.sin(0.6), 0.0)
    b = FENCE.check(p, out)
    assert b is not None and b.predicted and b.where == "radius" and b.out_m == pytest.approx(2.2)
    assert FENCE.check(p, (-out[0], -out[1], 0.0)) is None  # the same speed inward
    assert FENCE.check(p, (-out[1], out[0], 0.0)) is None  # along the wall


@pytest.mark.parametrize("room_m", [0.3, 2.0, 7.0, 15.0])
def test_that_a_vehicle_held_to_the_fences_limit_on_v_c_is_never_a_predicted_breach(room_m):
    # fence.limit caps the speed toward the wall at what can still stop in the room left (the same
    # stopping distance as the prediction's): a vehicle flying that V_C is no alarm, a little faster is
    f = FENCE.fence
    bearing = 2.2
    p = (f.center_e_m + (f.radius_m - room_m) * math.cos(bearing),
         f.center_n_m + (f.radius_m - room_m) * math.sin(bearing), 10.0)
    wanted = (20.0 * math.cos(bearing), 20.0 * math.sin(bearing), 0.0)  # straight out, fast
    ve, vn, _ = f.limit(p, wanted)
    speed = math.hypot(ve, vn)
    assert 0 < speed < 20.0 and speed <= 0.8 * room_m + 1e-9
    assert FENCE.check(p, (ve, vn, 0.0)) is None
    if room_m > 7.8:  # where the braking, not the ramp, is the limit: the margin's worth faster is a breach
        faster = stoppable_m_s(room_m + FENCE.margin_m + 0.5)
        assert FENCE.check(p, (faster * math.cos(bearing), faster * math.sin(bearing), 0.0)).predicted


def test_that_the_ceiling_is_held_and_the_floor_only_by_a_real_breach():
    assert FENCE.check((3.0, -2.0, 31.5), (0.0, 0.0, 0.0)).where == "ceiling"
    assert FENCE.check((3.0, -2.0, 28.0), (0.0, 0.0, 3.0)).predicted  # 2 m below, climbing at 3 m/s
    assert FENCE.check((3.0, -2.0, 1.5), (0.0, 0.0, -3.0)) is None  # a descent to the floor is no breach
    assert FENCE.check((3.0, -2.0, 0.5), (0.0, 0.0, 0.0)).where == "floor"  # 1.5 m below the floor


def test_that_the_stopping_distance_is_reaction_plus_braking():
    assert FENCE.stopping_m(0.0) == 0.0 and FENCE.stopping_m(-3.0) == 0.0
    assert FENCE.stopping_m(2.0) == pytest.approx(2.0 * 0.5 + 4.0 / 5.0)


def feed(watchdog, errors, dt=0.05, saturated=True, t0=0.0):
    verdict = None
    for k, e in enumerate(errors):
        verdict = watchdog.update(t0 + k * dt, e, saturated) or verdict
        if verdict is not None:
            return verdict, t0 + k * dt
    return None, None


def test_that_a_gap_growing_while_saturated_is_falling_back_after_growth_s():
    wd = DivergenceWatchdog(WatchdogParams(min_error_m=2.0, growth_m_s=0.3, growth_s=3.0, rate_tau_s=0.5))
    errors = [1.0 + 0.9 * 0.05 * k for k in range(400)]  # 0.9 m/s from 1 m
    verdict, t = feed(wd, errors)
    assert verdict is not None and verdict.rule == "falling back"
    assert verdict.text.startswith("diverging: ") and "behind and falling back at 0.9 m/s" in verdict.text
    assert 1.0 / 0.9 + 3.0 - 0.06 <= t <= 1.0 / 0.9 + 3.0 + 0.5  # crossed 2 m at 1.1 s, then 3 s (one sample's step)


def test_that_the_same_growth_unsaturated_is_left_to_the_far_rule():
    wd = DivergenceWatchdog(WatchdogParams(max_error_m=5.0, max_error_s=5.0))
    verdict, t = feed(wd, [1.0 + 0.9 * 0.05 * k for k in range(400)], saturated=False)
    assert verdict is not None and verdict.rule == "far" and t == pytest.approx(4.0 / 0.9 + 5.0, abs=0.1)


def test_that_far_but_closing_never_fires_and_a_gap_starts_again():
    wd = DivergenceWatchdog(WatchdogParams(max_error_m=5.0, max_error_s=2.0))
    assert feed(wd, [12.0 - 0.5 * 0.05 * k for k in range(400)])[0] is None  # closing at 0.5 m/s
    wd = DivergenceWatchdog(WatchdogParams(max_error_m=5.0, max_error_s=2.0))
    assert feed(wd, [6.0] * 30)[0] is None  # 1.5 s far
    assert feed(wd, [6.0] * 30, t0=10.0)[0] is None  # after a gap (a lost target): counted again from zero
    assert feed(wd, [6.0] * 50, t0=20.0)[0] is not None


def test_that_the_battery_rule_ignores_unknown_and_orders_its_thresholds():
    rule = BatteryRule(warn_pct=30.0, land_pct=15.0)
    assert [rule.verdict(p) for p in (-1.0, math.nan, 100.0, 29.0, 14.9, 0.0)] == [
        None, None, None, "warn", "land", "land"]
    with pytest.raises(ValueError):
        BatteryRule(warn_pct=130.0)


@pytest.mark.parametrize(("values", "law", "output"), [
    ({}, "paper", "velocity"),  # the bundled AR Drone
    ({"connect": "tcp:127.0.0.1:5760"}, "preview", "attitude"),  # any other vehicle
    ({"connect": "tcp:127.0.0.1:5760", "paper": True}, "paper", "velocity"),
    ({"connect": "tcp:127.0.0.1:5760", "output": "velocity"}, "preview", "velocity"),
    ({"law": "preview"}, "preview", "velocity"),
])
def test_that_the_law_and_the_output_are_the_vehicles_defaults_unless_given(values, law, output):
    opts = options.from_values(FlyOptions, values, "a flight")
    got_law, got_output, why = opts.law_and_output()
    assert (got_law, got_output) == (law, output) and why


def test_that_paper_and_the_preview_law_together_are_a_config_error():
    opts = options.from_values(FlyOptions, {"paper": True, "law": "preview"}, "a flight")
    with pytest.raises(ConfigError, match="--paper flies the paper's law"):
        opts.law_and_output()


def test_that_time_not_credited_counts_toward_no_verdict():
    # a backlog read at once after a stall: 20 s of a growing gap, credited nothing
    wd = DivergenceWatchdog(WatchdogParams())
    for k in range(400):
        assert wd.update(0.05 * k, 1.0 + 0.05 * k, True, credit_s=0.0) is None
    assert wd.rate_m_s == pytest.approx(1.0, abs=0.01)  # the rate is still the vehicle's own
