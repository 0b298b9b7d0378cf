"""Formations (core/formation.py, tools/formation_sim.py): the slots' frame, the assignment that
crosses nobody, the reassignment when the target turns round, and random formations offline in
which no two vehicles ever come nearer than the minimum separation."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_gcs.core.errors import MissionError
from apf_gcs.core.formation import Formation, FormationParams, assign, neighbours, slot_point, slot_velocity
from apf_gcs.core.mission import compile_mission, load_mission
from apf_gcs.core.obstacles import ObstacleField
from apf_gcs.tools.cli import main
from apf_gcs.tools.formation_sim import simulate_formation


def test_the_heading_frame_on_an_asymmetric_case():
    # the target at (10, 20, 3) heading north: a slot 1 m ahead and 2 m to the left is 2 m west, 1 m north
    assert slot_point((10.0, 20.0, 3.0), math.pi / 2, (1.0, 2.0, 0.5), "heading") == pytest.approx((8.0, 21.0, 3.5))
    assert slot_point((10.0, 20.0, 3.0), math.pi / 2, (1.0, 2.0, 0.5), "enu") == pytest.approx((11.0, 22.0, 3.5))
    # the slot's velocity is the point's derivative as the frame turns (omega x r)
    h, r, dt, offset = 0.3, 0.4, 1e-6, (1.0, -2.0, 0.0)
    numeric = np.subtract(slot_point((0.0, 0.0, 0.0), h + r * dt, offset, "heading"),
                          slot_point((0.0, 0.0, 0.0), h - r * dt, offset, "heading")) / (2 * dt)
    assert slot_velocity((0.0, 0.0, 0.0), h, r, offset, "heading") == pytest.approx(tuple(numeric), abs=1e-6)


def test_that_the_assignment_crosses_nobody():
    vehicles = [(0.0, 0.0, 1.0), (0.0, 2.0, 1.0)]
    slots = [(5.0, 2.5, 1.0), (5.0, -0.5, 1.0)]  # in order, vehicle 1 would fly up across vehicle 2's path
    assert assign(vehicles, slots) == [1, 0]


def test_that_the_slots_are_reassigned_when_the_target_turns_round():
    f = Formation([(2.0, 0.0, 0.0), (-2.0, 0.0, 0.0)], FormationParams(turn_rate_deg_s=90.0))
    east, west = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)
    aims = f.update(0.0, (0.0, 0.0, 1.0), east, [(2.0, 0.0, 1.0), (-2.0, 0.0, 1.0)])
    assert [a[0][0] for a in aims] == pytest.approx([2.0, -2.0]) and f.assignment == [0, 1]
    t, positions = 0.0, [(2.0, 0.0, 1.0), (-2.0, 0.0, 1.0)]
    for _ in range(60):  # the target turns west; the vehicles stay where they were
        t += 0.05
        f.update(t, (0.0, 0.0, 1.0), west, positions)
    assert abs(math.cos(f.heading_rad)) == pytest.approx(1.0) and math.cos(f.heading_rad) < 0
    assert f.assignment == [1, 0] and f.reassignments == 1  # the lead slot is now west: the west vehicle's


def test_that_a_measured_course_led_by_its_estimates_lag_keeps_an_outer_slot_on_its_circle():
    """A target on a 2 m circle at 0.7 m/s, its velocity estimated from 20 Hz samples (a feed's
    VelocityEstimator, 0.3 s): the slot 2 m to its right should stay on the 4 m circle. Followed as
    measured it trails by about 2 m x omega x 0.3 s; led by the 0.3 s, by little."""
    from apf_gcs.flight.targets import VelocityEstimator

    omega, r = 0.35, 2.0
    errors = {}
    for lead in (0.0, 0.3):
        f, est = Formation([(0.0, -2.0, 0.0)], FormationParams()), VelocityEstimator(0.3)
        worst = 0.0
        for k in range(400):
            t = k * 0.05
            a = omega * t
            p = (r * math.cos(a), r * math.sin(a), 1.0)
            est.add(t, p)
            (point, _), = f.update(t, p, est.velocity, [(0.0, 0.0, 1.0)], course_lead_s=lead)
            if t > 5.0:  # the estimate and the frame have settled
                exact = slot_point(p, a + math.pi / 2, (0.0, -2.0, 0.0), "heading")  # on the course's tangent
                worst = max(worst, math.dist(point, exact))
        errors[lead] = worst
    assert errors[0.0] > 0.15 and errors[0.3] < errors[0.0] / 3, errors


def test_that_another_vehicle_is_an_obstacle_whose_closing_speed_is_shared():
    params = FormationParams(min_separation_m=1.0)
    others = neighbours(0, [((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), ((3.0, 0.0, 1.0), (1.0, 0.0, 0.0)), None], params)
    assert len(others) == 1 and others[0].share == 0.5 and others[0].velocity_enu_m_s == (1.0, 0.0, 0.0)
    field = ObstacleField(others)
    side_by_side = field.limit((0.0, 0.0, 1.0), (1.0, 0.0, 0.0))  # flying on with the other: not slowed
    assert side_by_side == pytest.approx((1.0, 0.0, 0.0))
    still = ObstacleField(neighbours(0, [None, ((3.0, 0.0, 1.0), (0.0, 0.0, 0.0))], params))
    toward = still.limit((0.0, 0.0, 1.0), (3.0, 0.0, 0.0))[0]
    assert toward == pytest.approx(0.5 * still.approach_limit_m_s(3.0 - 1e-3 - 1.0), rel=1e-6)


def test_the_mission_files_formation_and_its_one_line_errors():
    traj = load_mission("figure_eight_three")
    slots, params = traj.formation
    assert slots == [(0.0, -2.0, 0.0), (0.0, 0.0, 0.0), (0.0, 2.0, 0.0)] and params.frame == "heading"
    base = {"start_m": [0, 0, 1], "path": []}
    for bad, where in [({"slots_m": []}, "formation.slots_m"), ({"slots_m": [[0, 0]], "frame": "ned"}, "frame"),
                       ({"slots_m": [[0, 0], [0, 0.5]]}, "formation.slots_m[1]: is 0.50 m from slot 0"),
                       ({"slots_m": [[0, 0]], "spacing": 2}, "unknown key")]:
        with pytest.raises(MissionError) as e:
            compile_mission({**base, "formation": bad})
        assert where in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_that_simulate_flies_a_formation_mission_and_reports_each_vehicle(tmp_path, capsys):
    assert main(["simulate", "figure_eight_three", "--out", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["vehicles"] == 3 and summary["inside_separation_s"] == 0.0
    assert max(summary["slot_rms_m"]) < 0.15 and summary["min_separation_m"] >= 1.0
    assert (tmp_path / "figure_eight_three.png").stat().st_size > 10_000
    assert (tmp_path / "figure_eight_three.csv").read_text().count("\n") == 3 * 4001 + 1


RANDOM_FORMATIONS = 200 if os.environ.get("APF_LONG") else 6


@settings(max_examples=RANDOM_FORMATIONS, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1))
def test_that_in_random_formations_no_two_vehicles_come_nearer_than_the_minimum(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    slots: list = []
    while len(slots) < n:  # slots at least 1.5 m apart, within 4 m of the target
        s = (float(rng.uniform(-4, 4)), float(rng.uniform(-4, 4)), 0.0)
        if all(math.dist(s, q) >= 1.5 for q in slots):
            slots.append(s)
    points = [[float(x), float(y)] for x, y in rng.uniform(-8, 8, size=(4, 2))]
    doc = {"start_m": [0, 0, 2], "drone_start_m": [0, 0, 0], "start_delay_s": 5,
           "speed_m_s": float(rng.uniform(0.3, 2.0)), "duration_s": 30,
           "path": [{"polyline": {"points_m": [[0, 0], *points]}}]}
    frame = ("heading", "enu")[int(rng.integers(2))]
    res = simulate_formation(compile_mission(doc), slots, FormationParams(min_separation_m=1.0, frame=frame),
                             duration_s=30.0)
    summary = res.summary()
    assert summary["inside_separation_s"] == 0.0 and summary["min_separation_m"] >= 1.0, (seed, n, frame, summary)


@settings(max_examples=RANDOM_FORMATIONS, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1))
def test_that_formations_assembling_from_their_homes_and_turning_sharp_corners_keep_the_minimum(seed):
    """Issue 32's offline half: the homes in a line along the course or across it, closer together than the
    slots, scattered, or under the slots; a polyline turning 60-150 deg at every corner (testing.formation_scenes:
    ``benchmarks/studies/formation_sweep.py`` flies 10,000 of them)."""
    from apf_gcs.testing.formation_scenes import corners, formation_scene, judge_formation

    s = formation_scene(seed)
    path = s.doc["path"][0]["polyline"]["points_m"]
    headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(path[:-1], path[1:], strict=True)]
    turns = [abs(math.degrees(math.remainder(b - a, 2 * math.pi))) for a, b in zip(headings[:-1], headings[1:],
                                                                                   strict=True)]
    assert turns and all(60 - 1e-6 <= x <= 150 + 1e-6 for x in turns), turns  # the scene is what it says
    assert corners(np.random.default_rng(seed), 3)[0] == [0.0, 0.0]
    v = judge_formation(s)
    assert v.ok, v


def test_that_a_measured_course_turns_the_frame_no_faster_than_the_outer_slot_can_follow_within_the_speed_limit():
    # slots out to 4 m; the target at 1.5 m/s; the vehicles' limit 2 m/s: omega <= 0.5 / 4 = 0.125 rad/s
    slow = Formation([(0.0, 4.0, 0.0), (0.0, -4.0, 0.0)], FormationParams(max_slot_speed_m_s=2.0))
    free = Formation([(0.0, 4.0, 0.0), (0.0, -4.0, 0.0)], FormationParams())
    assert slow.turn_rate_bound_rad_s(1.5) == pytest.approx(0.125)
    assert free.turn_rate_bound_rad_s(1.5) == pytest.approx(math.radians(45.0))
    assert slow.turn_rate_bound_rad_s(2.5) == 0.0  # the target alone is at the limit: the frame waits
    for f in (slow, free):
        f.update(0.0, (0.0, 0.0, 0.0), (1.5, 0.0, 0.0), [(0.0, 4.0, 0.0), (0.0, -4.0, 0.0)])
        f.update(1.0, (1.5, 0.0, 0.0), (0.0, 1.5, 0.0), [(1.5, 4.0, 0.0), (1.5, -4.0, 0.0)])  # it turned north
    assert slow.heading_rad == pytest.approx(0.125) and free.heading_rad == pytest.approx(math.radians(45.0))
    with pytest.raises(ValueError, match="max_slot_speed_m_s"):
        FormationParams(max_slot_speed_m_s=0.0)
