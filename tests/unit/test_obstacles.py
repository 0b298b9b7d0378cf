"""The obstacles (core/obstacles.py): each shape's distance and normal, the repulsion as the
gradient of its potential, the filter's bound, the way out of the classic trap, the mission
file's obstacles, and random scenes where no margin may be crossed (CI runs a few; the
10,000 of the goal are benchmarks/studies/obstacles.py's, or APF_LONG=1)."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from apf_gcs.core.errors import MissionError
from apf_gcs.core.fence import stoppable_m_s
from apf_gcs.core.formation import FormationParams, neighbours
from apf_gcs.core.mission import compile_mission
from apf_gcs.core.obstacles import AvoidParams, ObstacleField, avoid_params_for
from apf_gcs.core.shapes import Sphere, box, cylinder, no_fly, translated
from apf_gcs.testing.scenes import judge, scene
from apf_gcs.tools.offline import simulate

POINT = st.tuples(*(st.floats(-6.0, 6.0, allow_nan=False),) * 3)
SHAPES = {
    "sphere": Sphere((1.0, -0.5, 2.0), 1.2, margin_m=0.3),
    "cylinder": cylinder((0.5, 1.5), 0.8, floor_m=0.0, ceiling_m=3.0),
    "box": box((-1.0, -2.0, 0.5), (2.0, 0.5, 2.5)),
    "concave no-fly zone": no_fly(((0, 0), (4, 0), (4, 4), (2, 1.5), (0, 4)), floor_m=1.0, ceiling_m=5.0),
}


def numeric_gradient(f, p, h=1e-6):
    return np.array([(f(tuple(p + h * e)) - f(tuple(p - h * e))) / (2 * h) for e in np.eye(3)])


@pytest.mark.parametrize("name", SHAPES)
@settings(max_examples=150, deadline=None, derandomize=True)
@given(p=POINT)
def test_that_the_normal_is_the_gradient_of_the_distance(name, p):
    ob = SHAPES[name]
    d, n = ob.clearance(p)
    assert math.isfinite(d) and math.isclose(math.hypot(*n), 1.0, rel_tol=1e-9)
    g = numeric_gradient(lambda q: ob.clearance(q)[0], np.array(p))
    around = [ob.clearance(tuple(np.array(p) + k * 1e-5 * e))[1] for e in np.eye(3) for k in (-1, 1)]
    if all(np.allclose(m, n, atol=1e-6) for m in around):  # off the ridges, where the nearest point jumps
        assert_allclose(n, g, atol=1e-4)


def test_the_distances_of_an_asymmetric_case_by_hand():
    c = cylinder((1.0, 2.0), 0.5, floor_m=0.0, ceiling_m=3.0)
    d, n = c.clearance((1.0, 4.0, 1.0))  # north of it
    assert d == pytest.approx(1.5) and n == pytest.approx((0.0, 1.0, 0.0))
    d, n = c.clearance((4.0, 2.0, 7.0))  # east of the rim and above it: 2.5 m out, 4 m up
    assert d == pytest.approx(math.hypot(2.5, 4.0)) and n == pytest.approx((2.5 / d, 0.0, 4.0 / d))
    assert c.clearance((1.2, 2.0, 2.5))[0] == pytest.approx(-0.3)  # inside: 0.3 m to the wall, 0.5 m to the lid
    b = box((0.0, 0.0, 0.0), (2.0, 1.0, 4.0))
    d, n = b.clearance((1.0, -3.0, 1.0))  # south of it
    assert d == pytest.approx(3.0) and n == pytest.approx((0.0, -1.0, 0.0))
    z = no_fly(((0, 0), (4, 0), (4, 4), (2, 1.5), (0, 4)))
    assert z.clearance((2.0, 3.0, 1.0))[0] > 0  # in the notch: outside
    assert z.clearance((0.5, 0.5, 1.0))[0] == pytest.approx(-0.5)


def test_that_the_repulsion_is_the_negative_gradient_of_khatibs_potential():
    ob = cylinder((0.0, 0.0), 1.0)
    pp = AvoidParams(vortex=False, max_repulsion_m_s=100.0)
    field = ObstacleField((ob,), pp)

    def potential(q):
        rho = ob.clearance(q)[0] - ob.margin_m
        return 0.5 * pp.gain_m3_s * (1 / rho - 1 / pp.influence_m) ** 2 if rho < pp.influence_m else 0.0

    for p in [(2.0, 0.3, 1.0), (-1.3, 1.4, 0.0), (0.2, -2.4, 5.0)]:
        _, a = field.shape(p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (9.0, 9.0, 0.0))
        assert_allclose(a.repulsion_enu_m_s, -numeric_gradient(potential, np.array(p)), rtol=1e-4)
    _, far = field.shape((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (9.0, 9.0, 0.0))
    assert far.repulsion_enu_m_s == (0.0, 0.0, 0.0)  # beyond the reach


@settings(max_examples=300, deadline=None)
@given(p=POINT, vc=POINT, v=POINT)
def test_that_the_filter_never_leaves_a_speed_toward_an_obstacle_above_its_bound(p, vc, v):
    """Wherever the vehicle is clear of every margin (then standing still meets every bound), among
    obstacles that overlap and a concave one."""
    field = ObstacleField(tuple(SHAPES.values()), avoid_params_for("multirotor"))
    assume(field.clearance_m(p) >= field.params.buffer_m)
    out = field.limit(p, vc, v)
    for rho, n in field.clearances(p):
        allowed = field.approach_limit_m_s(rho)
        assert -np.dot(out, n) <= allowed + 1e-6
    inside = ObstacleField((cylinder((0.0, 0.0), 1.0),))
    out = inside.limit((1.2, 0.0, 1.0), (-1.0, 0.5, 0.0))  # in the margin, flying in: it flies out
    assert out[0] >= inside.params.retreat_gain_1_s * (inside.params.buffer_m + 0.3) - 1e-9
    far = ObstacleField((cylinder((50.0, 50.0), 1.0),))
    assert far.limit(p, vc) == vc  # an obstacle far away changes nothing


def test_the_filter_bound_is_what_a_vehicle_stops_from_and_inside_the_buffer_a_retreat():
    pp = AvoidParams()
    field = ObstacleField((cylinder((0.0, 0.0), 1.0),), pp)
    assert field.approach_limit_m_s(2.0) == pytest.approx(stoppable_m_s(2.0 - pp.buffer_m, pp.react_s,
                                                                        pp.brake_m_s2))
    assert field.approach_limit_m_s(0.0) == pytest.approx(-pp.retreat_gain_1_s * pp.buffer_m)
    # 2 m east of the margin, flying west at 3 m/s: what is left westward is the bound
    out = field.limit((1.0 + 0.5 + 2.0, 0.0, 1.0), (-3.0, 0.7, 0.0))
    assert out == pytest.approx((-field.approach_limit_m_s(2.0), 0.7, 0.0))


def test_that_the_estimates_accuracy_grows_the_worlds_margins_and_not_the_other_vehicles():
    pp = AvoidParams()  # 2x the reported accuracy, at most 1 m; not reported: none
    assert (pp.pad_m(math.nan), pp.pad_m(0.285), pp.pad_m(14.1)) == (0.0, pytest.approx(0.57), 1.0)
    assert AvoidParams(accuracy_pad=0.0).pad_m(0.3) == 0.0
    pole = cylinder((0.0, 0.0), 0.3, margin_m=0.5)
    field = ObstacleField((pole,), pp, pad_m=0.4)
    p, vc = (0.3 + 0.5 + 0.2, 0.0, 1.0), (-1.0, 0.3, 0.0)  # 0.2 m outside the margin, flying at it
    assert field.clearance_m(p) == pytest.approx(-0.2)  # inside the grown margin
    out, seen = field.shape(p, vc, vc, (-5.0, 0.0, 1.0))
    assert out[0] > 0.0  # so it backs off, where the margin alone lets it come on
    assert ObstacleField((pole,), pp).limit(p, vc)[0] < 0.0
    assert seen.clearance_m == pytest.approx(0.2)  # reported to the margin itself, not the grown one
    # another vehicle's sphere joins the world's pole: the pole is padded, the vehicle is not
    other = neighbours(1, [((0.0, 3.0, 1.0), (0.0, 0.0, 0.0)), None], FormationParams(min_separation_m=1.0))
    both = field.with_others(other)
    at = (0.0, 3.0 - 1.3, 1.0)
    assert [rho for rho, _ in both.clearances(at)] == pytest.approx([1.7 - 0.8 - 0.4, 0.3 - 1e-3])
    assert both.pad_m == 0.4 and field.with_obstacles((pole,)).pad_m == 0.4


def test_that_px4s_reported_accuracy_reaches_the_vehicle_state_and_a_bad_one_is_counted_not_kept():
    from apf_gcs.flight.vehicle import VehicleState
    from apf_gcs.mavlink.decode import decode
    from apf_gcs.mavlink.dialect import mavlink as m2

    def status(accuracy):  # ESTIMATOR_STATUS as PX4 SIH sent it in flight (flags 895, 0.285 m)
        return decode(m2.MAVLink_estimator_status_message(0, 895, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, accuracy, 0.5))

    v = VehicleState()
    v.compid = 1
    assert math.isnan(v.horiz_accuracy_m)
    v.update(status(0.285), 1, 0.0)
    assert v.horiz_accuracy_m == pytest.approx(0.285) and v.estimator_ok is True
    for bad in (math.nan, math.inf, -1.0):
        v.update(status(bad), 1, 0.0)
    assert v.horiz_accuracy_m == pytest.approx(0.285) and v.stats["rejected_accuracy"] == 3
    # ArduPilot's EKF_STATUS_REPORT gives test ratios, not metres: no accuracy, nothing counted
    ekf = decode(m2.MAVLink_ekf_status_report_message(0x33F, 0.1, 0.4, 0.1, 0.1, 0.0))
    assert ekf.horiz_accuracy_m is None
    v.update(ekf, 1, 0.0)
    assert v.horiz_accuracy_m == pytest.approx(0.285) and v.stats["rejected_accuracy"] == 3


CLASSIC_TRAP = {"name": "trap", "start_m": [0, 0, 1.5], "drone_start_m": [0, 0, 1.5], "duration_s": 40,
                "path": [{"hold": {"duration_s": 1}}, {"line": {"to_m": [8, 0], "speed_m_s": 2.0}},
                         {"hold": {"duration_s": 30}}],
                "obstacles": [{"box": {"min_m": [3.5, -2, 0], "max_m": [4.0, 2, 5], "name": "wall"}}]}


@pytest.mark.parametrize("config", [("rigid-body", "preview", "attitude"), ("ardrone", "paper", "velocity")])
def test_that_a_target_straight_behind_a_wall_is_reached_round_it_and_without_the_vortex_is_not(config):
    traj = compile_mission(CLASSIC_TRAP)
    model, law, output = config
    field = ObstacleField(traj.obstacles)
    for vortex in (True, False):
        avoid = replace(avoid_params_for("multirotor" if model == "rigid-body" else "ardrone"), vortex=vortex)
        log = simulate(traj, model=model, law=law, output=output, avoid=avoid).log
        clearance = min(field.clearance_m(tuple(p)) for p in log[:, 7:10])
        assert clearance >= 0.0, (vortex, clearance)
        reached = log[(log[:, -1] < 0.3) & (log[:, 0] > 5.0), 0]
        if vortex:
            assert len(reached) and reached[0] < 25.0, "the vehicle did not get round the wall"
        else:  # pure APF and the filter: stuck at the wall, the target straight behind it
            assert not len(reached)


def test_that_only_a_lasting_stall_chooses_the_vortexs_side_again():
    """A wall east-west of the vehicle (x = 0.5 m beyond it): the vortex's side, chosen with the target to
    the north-east, pushes north along the wall; the target has gone round to the south."""
    field = ObstacleField((box((1.0, -5.0, 0.0), (1.5, 5.0, 4.0), margin_m=0.3),), avoid_params_for("ardrone"))
    p, still = (0.4, 0.0, 1.5), (0.0, 0.0, 0.0)
    east = (1.0, 0.0, 0.0)  # what the attraction wants: into the wall

    def vortex_north(t_s, target, v=still):
        _, seen = field.shape(p, east, east, target, v, t_s=t_s)
        return seen.vortex_enu_m_s[1] > 0

    assert vortex_north(0.0, (3.0, 2.0, 1.5))  # the target to the north-east: round the north end
    south = (3.0, -2.0, 1.5)
    assert all(vortex_north(t, south) for t in np.arange(0.05, 2.95, 0.05))  # hysteresis: kept while it stalls
    assert vortex_north(3.0, south, v=(0.0, 0.3, 0.0))  # moving: no stall, the timer starts again
    assert all(vortex_north(t, south) for t in np.arange(3.05, 6.0, 0.05))  # 2.95 s still: not yet
    assert not vortex_north(6.1, south)  # 3 s still: chosen again, toward the target
    assert field.memory.rechosen == 1
    inside = ObstacleField(field.obstacles, field.params)  # a target inside the margin: its nearest point is right
    for t in np.arange(0.0, 10.0, 0.05):
        inside.shape(p, east, east, (1.2 if t else 3.0, 2.0 if not t else -2.0, 1.5), still, t_s=float(t))
    assert inside.memory.rechosen == 0


def test_that_a_vehicle_held_against_a_no_fly_zone_by_a_stale_vortex_side_goes_round_it():
    """Seed 1208 of the sweep (the AR Drone's paper law, velocity output): the side was chosen while the
    target drove past on the east; it then stopped to the west, and the vehicle stood 26 s at the zone's
    north-east edge until the lasting stall chose the side again."""
    verdict = judge(scene(1208))
    assert verdict.config == ("ardrone", "paper", "velocity") and verdict.ok, verdict


@pytest.mark.parametrize("seed", [8604, 5679])
def test_that_the_ar_drone_takes_back_a_winds_push_toward_a_margin_and_is_not_held_on_the_ground(seed):
    """The 10,000-run sweep's worst wind crossing (8604: the paper law's velocity output in 0.84 m/s of
    wind, 0.18 m inside a margin for 4.7 s) and its one trap (5679: on the ground under a sphere for
    27 s), both with the filter taking back the measured excess once (excess_gain 1); at the AR Drone's
    3 each keeps its margin and gets away."""
    s = scene(seed)
    verdict = judge(s)
    assert verdict.config[0] == "ardrone" and verdict.ok, verdict
    assert not judge(s, avoid_params_for("ardrone", {"excess_gain": 1.0})).ok


def test_the_mission_files_obstacles_and_their_one_line_errors():
    base = {"start_m": [0, 0, 1], "path": []}
    doc = {**base, "obstacles": [{"cylinder": {"center_m": [1, 2], "radius_m": 0.5}},
                                 {"sphere": {"center_m": [0, 0, 3], "radius_m": 1, "margin_m": 0.2}},
                                 {"box": {"min_m": [0, 0, 0], "max_m": [1, 1, 1], "name": "crate"}},
                                 {"no_fly": {"points_m": [[0, 0], [2, 0], [1, 2]], "ceiling_m": 10}}]}
    obs = compile_mission(doc).obstacles
    assert [o.name for o in obs] == ["cylinder", "sphere", "crate", "no_fly"] and obs[1].margin_m == 0.2
    for bad, where in [
        ({"cone": {}}, "obstacles[0].cone: unknown obstacle"),
        ({"sphere": {"center_m": [0, 0], "radius_m": 1}}, "obstacles[0].sphere.center_m"),
        ({"cylinder": {"center_m": [0, 0], "radius_m": -1}}, "obstacles[0].cylinder.radius_m"),
        ({"cylinder": {"center_m": [0, 0], "radius_m": 1, "floor_m": 3, "ceiling_m": 2}}, "ceiling_m"),
        ({"box": {"min_m": [1, 0, 0], "max_m": [0, 1, 1]}}, "obstacles[0].box: obstacle box: min_m"),
        ({"no_fly": {"points_m": [[0, 0], [1, 1], [2, 2]]}}, "enclose an area"),
        ({"sphere": {"center_m": [0, 0, 0], "radius_m": float("nan")}}, "radius_m"),
        ({"sphere": {"center_m": [0, 0, 0], "radius_m": 1, "margin_m": 1, "colour": "red"}}, "unknown key"),
    ]:
        with pytest.raises(MissionError) as e:
            compile_mission({**base, "obstacles": [bad]})
        assert where in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_that_a_missions_avoidance_overrides_the_fields_gains_and_nothing_else():
    base = {"start_m": [0, 0, 1], "path": [], "obstacles": [{"sphere": {"center_m": [0, 0, 3], "radius_m": 1}}]}
    traj = compile_mission({**base, "avoidance": {"influence_m": 2.0, "gain_m3_s": 0.3}})
    avoid = avoid_params_for("multirotor", traj.avoidance)
    assert (avoid.influence_m, avoid.gain_m3_s) == (2.0, 0.3)
    assert (avoid.react_s, avoid.brake_m_s2) == (avoid_params_for("multirotor").react_s, 1.5)  # its own stopping
    unpadded = avoid_params_for("multirotor", compile_mission({**base, "avoidance": {"accuracy_pad": 0}}).avoidance)
    assert unpadded.accuracy_pad == 0.0 and unpadded.pad_m(0.3) == 0.0
    for bad, where in [({"influence_m": -1}, "avoidance.influence_m: must be > 0"),
                       ({"accuracy_pad": -1}, "avoidance.accuracy_pad: must be >= 0"),
                       ({"accuracy_pad_max_m": float("nan")}, "avoidance.accuracy_pad_max_m"),
                       ({"react_s": 3}, "avoidance.react_s: unknown key")]:
        with pytest.raises(MissionError) as e:
            compile_mission({**base, "avoidance": bad})
        assert where in str(e.value), str(e.value)


def test_that_an_obstacle_moves_with_the_frame():
    moved = translated(cylinder((1.0, 2.0), 0.5, floor_m=0.0, ceiling_m=3.0), (0.5, -1.0, 2.5))
    assert moved.clearance((1.5, 1.0, 4.0))[0] == pytest.approx(-0.5)  # on its axis, above its old lid
    assert moved.clearance((1.5, 1.0, 2.4))[0] == pytest.approx(0.1)  # just under its new floor
    assert translated(Sphere((0.0, 0.0, 1.0), 1.0), (0.0, 0.0, 2.5)).clearance((0.0, 0.0, 5.5))[0] == pytest.approx(1.0)


RANDOM_RUNS = 10_000 if os.environ.get("APF_LONG") else 24


@settings(max_examples=RANDOM_RUNS, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1))
def test_that_in_random_scenes_no_margin_is_crossed_and_no_vehicle_is_trapped(seed):
    verdict = judge(scene(seed))
    assert verdict.ok, verdict


def test_that_any_time_inside_a_margin_is_an_error_and_a_clear_record_is_not():
    from apf_gcs.tools.summary import margin_entered

    assert margin_entered(None) is None and margin_entered({"min_clearance_m": 0.3, "inside_margin_s": 0.0}) is None
    assert margin_entered({"min_clearance_m": None, "inside_margin_s": 0.0}) is None  # no obstacle was ever near
    once = margin_entered({"min_clearance_m": -0.01, "inside_margin_s": 0.0})  # one sample inside: still an error
    assert once is not None and once.exit_code == 12 and "0.01 m in" in str(once)


def test_another_vehicles_pad_grows_the_filters_margin_but_not_the_clearance_it_reports():
    """A formation's neighbour (core.formation.neighbours): its margin is the minimum separation, grown by the
    pair's estimate uncertainty (pad_m) for the field and the filter only. 1.3 m from it, with a 1.0 m minimum
    and a 0.5 m pad, the vehicle is 0.3 m clear of the minimum (no margin entered: no exit 12), and yet
    inside the grown margin the filter keeps, so it is sent away."""
    other = Sphere((0.0, 0.0, 1.0), 1e-3, 1.0, name="vehicle 2", share=0.5, reach_m=0.5, pad_m=0.5)
    f = ObstacleField(()).with_others((other,))
    p = (1.3, 0.0, 1.0)
    safe, what = f.shape(p, (-0.5, 0.0, 0.0), (-0.5, 0.0, 0.0), (-1.0, 0.0, 1.0), v=(0.0, 0.0, 0.0))
    assert what.clearance_m == pytest.approx(0.3 - 1e-3, abs=1e-6)
    assert safe[0] > 0.0  # toward it was asked; away is flown
    assert f.clearance_m(p) == pytest.approx(-0.2 - 1e-3, abs=1e-6)  # the filter's own view: inside the grown one
    with pytest.raises(ValueError, match="pad_m"):
        Sphere((0.0, 0.0, 0.0), 0.1, 1.0, pad_m=math.nan)
