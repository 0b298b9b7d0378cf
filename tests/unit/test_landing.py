"""The landing on a moving pad (core.landing) as pure verdicts: a vehicle that follows its guidance
onto a deck, gates lost and regained, a pad that stops reporting, the commit height."""

import itertools
import math

import pytest

from apf_gcs.core.landing import Landing, LandingParams, Stage

DT = 0.05


def fly(landing: Landing, pad_at, offset_at=lambda t: (0.0, 0.0), lost_at=lambda t: False, z0=1.5,
        landed_below_m: float | None = None, until_s: float = 120.0, vel_at=None):
    """A vehicle that follows the guidance's height (a first-order climb rate loop) and sits ``offset_at(t)``
    from where the guidance puts it horizontally, at the pad's velocity (or ``vel_at(t)``); the deck (the pad's
    height) holds it up. Returns the stages
    it went through and the guidance of each step."""
    t, z, vz = 0.0, z0, 0.0
    stages, log = [], []
    x, y, _ = pad_at(0.0)[0]
    on_pad = True
    while t < until_s and not landing.done:
        (px, py, pz), (pvx, pvy) = pad_at(t)
        ox, oy = offset_at(t)
        if on_pad:  # it tracks the pad perfectly, but for the offset
            x, y = px + ox, py + oy
        vx, vy = (pvx, pvy) if on_pad else (0.0, 0.0)
        if vel_at is not None:
            vx, vy = vel_at(t)
        pad = None if lost_at(t) else (px, py, pz)
        g = landing.step(t, (x, y, z), (vx, vy, vz), pad, (pvx, pvy, 0.0),
                         landed=landed_below_m is not None and z <= pz + landed_below_m)
        if not stages or stages[-1] is not g.stage:
            stages.append(g.stage)
        log.append((t, z, g))
        vz = g.target_vel_enu_m_s[2] + 3.0 * (g.target_enu_m[2] - z)
        z = max(pz, z + vz * DT)
        if z == pz:
            vz = 0.0
        on_pad = g.track_pad
        t += DT
    return stages, log


def moving_pad(speed=1.0):
    return lambda t: ((speed * t, 0.0, 0.0), (speed, 0.0))


def test_that_a_vehicle_that_follows_its_guidance_touches_down_on_the_pad_once_committed():
    landing = Landing(LandingParams())
    stages, log = fly(landing, moving_pad())
    assert stages == [Stage.APPROACH, Stage.DESCEND, Stage.COMMITTED, Stage.TOUCHDOWN]
    td = landing.touchdown
    assert td is not None and td.how == "descent stopped" and td.error_m < 1e-9
    assert landing.attempt == 1 and not landing.aborts
    # the descent: at 0.5 m/s, slowing below 1 m to 0.3 m/s at the commit height and below; never faster
    rates = [(b[1] - a[1]) / DT for a, b in itertools.pairwise(log)]
    assert min(rates) > -0.5 * 1.25
    committed = [g.target_vel_enu_m_s[2] for _, _, g in log if g.stage is Stage.COMMITTED]
    assert committed and all(v == pytest.approx(-0.3) for v in committed[1:])  # (the first: the step that got there)
    assert landing.summary()["result"] == "landed"


def test_that_the_fence_floor_is_opened_only_over_the_pad_descending():
    landing = Landing(LandingParams())
    _, log = fly(landing, moving_pad())
    for _, _, g in log:
        assert g.floor_open == (g.stage in (Stage.DESCEND, Stage.COMMITTED, Stage.TOUCHDOWN))


def test_that_the_autopilots_landed_state_is_a_touchdown_too():
    landing = Landing(LandingParams())
    fly(landing, moving_pad(), landed_below_m=0.05)
    assert landing.touchdown is not None and landing.touchdown.how == "the autopilot's landed state"


def test_that_a_gate_lost_in_the_descent_aborts_climbs_back_and_retries_until_no_attempt_is_left():
    landing = Landing(LandingParams(attempts=2))
    # the vehicle drifts 0.6 m off the pad whenever it is below a metre: the gate (0.15 m + 0.3 m per m) is lost
    drift = {"on": False}

    def offset(t):
        return (0.6, 0.0) if drift["on"] else (0.0, 0.0)

    def pad(t):
        drift["on"] = bool(landing.stage is Stage.DESCEND and landing.h_ref_m < 1.0)
        return moving_pad()(t)

    stages, log = fly(landing, pad, offset)
    assert stages == [Stage.APPROACH, Stage.DESCEND, Stage.CLIMB, Stage.APPROACH, Stage.DESCEND, Stage.FAILED]
    assert [a.attempt for a in landing.aborts] == [1, 2]
    assert all("the gate was lost" in a.why and "from the pad's centre" in a.why for a in landing.aborts)
    assert landing.failure is not None and "no landing attempt left (2 of 2)" in landing.failure
    assert landing.touchdown is None
    first_climb = next(i for i, (_, _, g) in enumerate(log) if g.stage is Stage.CLIMB)
    retry = next(i for i in range(first_climb, len(log)) if log[i][2].stage is Stage.APPROACH)
    assert log[retry][1] >= 1.5 - 0.2 > log[first_climb][1]  # back up to the approach height before the retry


def test_that_a_pad_that_stops_reporting_is_a_climb_in_place_and_a_failure():
    landing = Landing(LandingParams())
    stages, log = fly(landing, moving_pad(), lost_at=lambda t: t > 3.0)
    assert stages[-2:] == [Stage.PAD_LOST, Stage.FAILED]
    assert landing.failure == "the pad stopped reporting"
    lost = [g for _, _, g in log if g.stage is Stage.PAD_LOST]
    assert lost and all(not g.track_pad and not g.floor_open for g in lost)
    assert all(g.target_vel_enu_m_s[:2] == (0.0, 0.0) for g in lost)  # held where the pad was last seen
    assert max(z for _, z, _ in log) >= 1.5 - 0.25  # back up to about the approach height


def test_that_below_the_commit_height_a_lost_gate_does_not_abort_but_leaving_the_pad_does():
    p = LandingParams(pad_radius_m=0.5)
    landing = Landing(p)
    t0 = {"t": None}

    def offset(t):  # 0.3 m off below the commit height: outside the cone there (0.15 + 0.3 h), on the deck still
        if landing.stage is Stage.COMMITTED:
            return (0.3, 0.0)
        return (0.0, 0.0)

    fly(landing, moving_pad(), offset)
    assert landing.touchdown is not None and not landing.aborts

    landing = Landing(p)

    def far(t):  # 0.45 m off: beyond three quarters of the pad's radius
        if landing.stage is Stage.COMMITTED:
            t0["t"] = t0["t"] if t0["t"] is not None else t
            return (0.45, 0.0)
        return (0.0, 0.0)

    fly(landing, moving_pad(), far, until_s=15.0)
    assert landing.aborts and "off the pad" in landing.aborts[0].why
    assert landing.touchdown is None


def test_that_no_gate_at_the_approach_height_fails_after_its_timeout_naming_the_limit():
    landing = Landing(LandingParams(approach_timeout_s=5.0))
    fly(landing, moving_pad(), offset_at=lambda t: (2.0, 0.0))
    assert landing.stage is Stage.FAILED and landing.attempt == 0
    assert landing.failure is not None and "no gate at the approach height for 5 s" in landing.failure
    assert "2.00 m from the pad's centre" in landing.failure


@pytest.mark.parametrize("kw, words", [({"commit_m": 2.0}, "commit height"), ({"attempts": 0}, "attempts"),
                                       ({"descent_m_s": 0.0}, "descent_m_s"), ({"cone_slope": math.nan}, "cone_slope")])
def test_that_bad_landing_parameters_are_one_line_errors(kw, words):
    with pytest.raises(ValueError, match=words):
        LandingParams(**kw)


def test_that_a_committed_descent_faster_than_the_pad_allows_aborts():
    landing = Landing(LandingParams())

    def vel(t):  # the vehicle overshoots to 1.6 m/s once committed, the pad drives on at 1 m/s
        return (1.6, 0.0) if landing.stage is Stage.COMMITTED else (1.0, 0.0)

    fly(landing, moving_pad(), until_s=8.0, vel_at=vel)
    assert landing.aborts and landing.aborts[0].why.startswith("too fast for the pad"), landing.aborts
    assert landing.touchdown is None


def test_that_a_touchdown_off_the_pad_is_reported_as_one_never_as_a_landing():
    landing = Landing(LandingParams(pad_radius_m=0.5))
    pad, still = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    t = 0.0
    while landing.stage is Stage.APPROACH:  # settled over the pad at the approach height
        landing.step(t, (0.0, 0.0, 1.5), still, pad, still)
        t += DT
    landing.step(t, (0.0, 0.0, 0.2), (0.0, 0.0, -0.3), pad, still)  # down to the commit height
    assert landing.stage is Stage.COMMITTED
    # knocked 0.6 m aside just as the autopilot says it is down
    landing.step(t + DT, (0.6, 0.0, 0.05), (0.0, 0.0, -0.3), pad, still, landed=True)
    assert landing.stage is Stage.TOUCHDOWN and landing.touchdown is not None
    s = landing.summary()
    assert s["result"] == "off the pad" and s["failure"].startswith("touched down off the pad: 0.60 m"), s


def test_that_a_touchdown_is_judged_where_the_vehicle_met_the_pad_not_after_the_ground_stopped_it():
    # a virtual pad on the ground (PX4's test): the vehicle rides it down at 1 m/s, the ground stops it dead while
    # the pad moves on, and the autopilot's landed state comes before the stop is confirmed (CI saw 1.00 m/s)
    landing = Landing(LandingParams())
    t, v = 0.0, (1.0, 0.0, 0.0)
    while landing.stage is Stage.APPROACH:
        landing.step(t, (t, 0.0, 1.5), v, (t, 0.0, 0.0), v)
        t += DT
    landing.step(t, (t, 0.0, 0.2), (1.0, 0.0, -0.3), (t, 0.0, 0.0), v)
    assert landing.stage is Stage.COMMITTED
    t += DT
    landing.step(t, (t + 0.03, 0.0, 0.05), (1.0, 0.0, -0.3), (t, 0.0, 0.0), v)  # the last moment in the air
    x_down = t + 0.03
    for k in range(1, 4):  # on the ground, still, the pad 5 cm further on each step; landed on the third
        landing.step(t + k * DT, (x_down, 0.0, 0.0), (0.0, 0.0, 0.0), (t + k * DT, 0.0, 0.0), v, landed=k == 3)
    td = landing.touchdown
    assert td is not None and td.how == "the autopilot's landed state"
    assert td.error_m == pytest.approx(0.03) and td.relative_speed_m_s == pytest.approx(0.0)
    assert landing.summary()["result"] == "landed", landing.summary()


def test_that_a_pad_that_speeds_up_under_the_vehicle_is_no_pad_to_land_on():
    landing = Landing(LandingParams())
    t_up = {"t": None}

    def pad(t):  # 1 m/s, then 3 m/s^2 once the descent begins (a ship that speeds up): the vehicle keeps up
        if landing.stage is Stage.DESCEND and t_up["t"] is None:
            t_up["t"] = t
        dt = 0.0 if t_up["t"] is None else t - t_up["t"]
        v = min(5.0, 1.0 + 3.0 * dt)
        return ((t, 0.0, 0.0), (v, 0.0))

    fly(landing, pad, until_s=30.0)
    assert landing.aborts and "the pad accelerates at" in landing.aborts[0].why, landing.aborts
    assert landing.aborts[0].t_s < t_up["t"] + 1.0  # within a second of its speeding up
    # the retry, on a pad at a steady 5 m/s again, may land: never while it accelerated
    assert landing.touchdown is None or landing.touchdown.t_s > t_up["t"] + 4.0 / 3.0


def circling_pad(speed_m_s: float, radius_m: float):
    """A pad on a circle, as ArduCopter SITL's ship sails: its centripetal acceleration speed^2 / radius."""
    w = speed_m_s / radius_m

    def at(t):
        c, s = math.cos(w * t), math.sin(w * t)
        return (radius_m * s, radius_m * (1.0 - c), 0.0), (speed_m_s * c, speed_m_s * s)
    return at


@pytest.mark.parametrize("speed, lands", [(3.0, True), (5.0, False)])
def test_that_a_descent_begins_only_on_a_pad_that_turns_well_inside_the_acceleration_limit(speed, lands):
    # on the 20 m radius: 0.45 m/s^2 at 3 m/s lands; 1.25 m/s^2 at 5 m/s is under the gate's 1.5, but a
    # descent begun there would read over it on the least noise low down: none begins (above 0.7 of 1.5)
    landing = Landing(LandingParams(approach_timeout_s=10.0))
    stages, _ = fly(landing, circling_pad(speed, 20.0), until_s=40.0)
    assert landing.pad_accel_m_s2 == pytest.approx(speed**2 / 20.0, rel=0.05)
    if lands:
        assert landing.touchdown is not None and not landing.aborts, landing.summary()
    else:
        assert stages == [Stage.APPROACH, Stage.FAILED] and landing.attempt == 0
        assert landing.failure is not None and "the pad accelerates at 1.2 m/s^2 (at most 1.05)" in landing.failure


def test_that_the_acceleration_margin_is_a_part_of_the_limit():
    with pytest.raises(ValueError, match="begin_accel_fraction must be at most 1"):
        LandingParams(begin_accel_fraction=1.5)


def descend_to(landing: Landing, h_m: float, pad_speed: float = 1.0) -> float:
    """A vehicle riding a pad at pad_speed down to h_m (perfectly over it); the time it got there."""
    t, v = 0.0, (pad_speed, 0.0, 0.0)
    while landing.stage is Stage.APPROACH:
        landing.step(t, (pad_speed * t, 0.0, 1.5), v, (pad_speed * t, 0.0, 0.0), v)
        t += DT
    h = 1.5
    while h > h_m:
        h -= 0.4 * DT
        landing.step(t, (pad_speed * t + 0.02, 0.0, h), (pad_speed, 0.0, -0.4), (pad_speed * t, 0.0, 0.0), v)
        t += DT
    return t


def test_that_a_vehicle_the_ground_holds_under_a_pad_that_moves_on_has_touched_down_where_it_met_it():
    # PX4 SIH on a virtual pad: its height estimate still says 0.45 m as the ground stops the vehicle dead, and
    # then rises at 0.2 m/s while it sits there (no vertical stop, by itself); the pad drives on at 1 m/s
    landing = Landing(LandingParams())
    t = descend_to(landing, 0.45)
    assert landing.stage is Stage.DESCEND and landing.touchdown is None
    x_down, z = 1.0 * t, 0.45
    for k in range(12):
        z += 0.2 * DT
        landing.step(t + k * DT, (x_down, 0.0, z), (0.0, 0.0, 0.2), ((t + k * DT), 0.0, 0.0), (1.0, 0.0, 0.0))
    td = landing.touchdown
    assert td is not None and td.how == "descent stopped" and not landing.aborts, landing.summary()
    assert td.error_m == pytest.approx(0.02, abs=0.01) and td.relative_speed_m_s == pytest.approx(0.0, abs=0.01)
    assert landing.summary()["result"] == "landed"


@pytest.mark.parametrize("case", ["descending", "too high", "pad slow"])
def test_that_a_vehicle_merely_behind_its_pad_has_not_touched_down(case):
    # stopped horizontally under a moving pad, but still descending, or above slow_below_m, or over a pad too
    # slow to tell, its height estimate rising: no contact (the air holds nothing)
    landing = Landing(LandingParams(attempts=1))
    pad_speed = 0.3 if case == "pad slow" else 1.0
    t = descend_to(landing, 1.2 if case == "too high" else 0.45, pad_speed)
    z, vz = (1.2 if case == "too high" else 0.45), (-0.4 if case == "descending" else 0.2)
    for k in range(12):
        z = max(0.05, z + vz * DT)
        landing.step(t + k * DT, (pad_speed * t, 0.0, z), (0.0, 0.0, vz), (pad_speed * (t + k * DT), 0.0, 0.0),
                     (pad_speed, 0.0, 0.0))
    assert landing.touchdown is None, landing.summary()
