"""The preview law (apf_gcs/preview.py): its reference, its estimator, the AR Drone's inverse,
and what it buys offline against the paper's law."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from apf_gcs.core.fence import Fence
from apf_gcs.flight.machine import Flight, FlightConfig
from apf_gcs.mavlink.autopilots import ARDUPILOT
from apf_gcs.core.law import LawParams, VehicleScales, track
from apf_gcs.core.mission import compile_mission, load_mission
from apf_gcs.tools.offline import Disturbances, simulate
from apf_gcs.core.preview import (AccelerationEstimator, PreviewLaw, PreviewParams, Reference, ardrone_tilt_commands,
                                  lookahead_reference)
from apf_gcs.flight.targets import MissionTarget, Offset, TargetBase, TargetSample

MISSION_DIR = Path(__file__).resolve().parents[2] / "missions"
PAPER_MISSIONS = ("rectangle", "triangle", "circle", "figure_eight")


def _line(speed=0.7):
    return compile_mission({"start_m": [0, 0, 1], "speed_m_s": speed, "start_delay_s": 0,
                            "path": [{"line": {"to_m": [20, 10]}}]})


def test_on_a_straight_line_the_reference_is_the_target_itself():
    traj = _line()
    for t in (3.0, 7.7, 12.1):
        ref = lookahead_reference(lambda dt, t=t: traj.at(t + dt), 0.8)
        p, v = traj.at(t)
        assert ref.position_enu_m == pytest.approx(p, abs=1e-9)
        assert ref.velocity_enu_m_s == pytest.approx(v, abs=1e-9)
        assert ref.accel_enu_m_s2 == pytest.approx((0, 0, 0), abs=1e-9)


def test_on_a_circle_the_reference_keeps_the_radius_and_carries_the_centripetal_acceleration():
    traj = compile_mission({"start_m": [2, 0, 1], "speed_m_s": 0.7, "start_delay_s": 0,
                            "path": [{"circle": {"center_m": [0, 0], "turns": 2}}]})
    t = 9.0
    ref = lookahead_reference(lambda dt: traj.at(t + dt), 0.8)
    p, _ = traj.at(t)
    assert ref.position_enu_m == pytest.approx(p, abs=2e-4)  # the window's inward cut, taken back
    # a = v^2 / r towards the centre
    a = ref.accel_enu_m_s2
    assert math.hypot(a[0], a[1]) == pytest.approx(0.7 ** 2 / 2.0, rel=0.02)
    inward = (-p[0] / 2.0, -p[1] / 2.0)
    assert (a[0] * inward[0] + a[1] * inward[1]) / math.hypot(a[0], a[1]) == pytest.approx(1.0, abs=1e-3)


def test_a_corner_is_turned_before_it_is_reached():
    traj = compile_mission({"start_m": [0, 0, 1], "speed_m_s": 1.0, "start_delay_s": 0,
                            "path": [{"polyline": {"points_m": [[10, 0], [10, 10]]}}]})
    corner_t = 10.0
    before = lookahead_reference(lambda dt: traj.at(corner_t - 0.4 + dt), 0.8)
    assert before.velocity_enu_m_s[1] > 0.05  # already turning north, 0.4 s early
    at = lookahead_reference(lambda dt: traj.at(corner_t + dt), 0.8)
    assert at.velocity_enu_m_s[:2] == pytest.approx((0.5, 0.5), abs=1e-6)  # half way through the turn
    assert at.accel_enu_m_s2[:2] == pytest.approx((-1.0 / 0.8, 1.0 / 0.8), rel=1e-6)
    far = lookahead_reference(lambda dt: traj.at(corner_t - 0.9 + dt), 0.8)
    assert far.velocity_enu_m_s == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)  # beyond the window: no effect


def test_an_altitude_step_becomes_a_climb_spread_over_the_window():
    traj = compile_mission({"start_m": [0, 0, 1], "start_delay_s": 0, "duration_s": 20,
                            "altitude_steps": [{"at_s": 10, "dz_m": 0.5}], "path": [{"hold": {"duration_s": 20}}]})
    h = 0.8
    climbs = [lookahead_reference(lambda dt, t=t: traj.at(t + dt), h).velocity_enu_m_s[2]
              for t in (9.0, 9.5, 10.0, 10.5, 11.0)]
    assert climbs[0] == climbs[-1] == 0.0
    assert climbs[2] == pytest.approx(0.5 / h)  # the peak, at the step
    assert 0 < climbs[1] < climbs[2] and 0 < climbs[3] < climbs[2]


def test_the_acceleration_estimate_uses_past_samples_only_and_settles_on_a_steady_acceleration():
    est = AccelerationEstimator(tau_s=0.3)
    for k in range(100):
        t = k * 0.05
        a = est.add(t, (0.5 * t, -0.2 * t, 0.0))
    assert a == pytest.approx((0.5, -0.2, 0.0), rel=1e-6)
    assert est.add(t, (99.0, 99.0, 99.0)) == a  # the same time again: nothing new
    assert est.add(t + 5.0, (1.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)  # after a gap: from zero
    est.add(t + 5.05, (40.0, 0.0, 0.0))
    assert math.dist(est.accel_enu_m_s2, (0, 0, 0)) == pytest.approx(5.0)  # held within max_m_s2


def test_the_ardrone_inverse_facing_north_rolls_right_for_an_eastward_push():
    s = VehicleScales()
    roll, pitch = ardrone_tilt_commands((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), math.pi / 2, 0.0, s)
    assert pitch == pytest.approx(0.0, abs=1e-12)
    assert roll == pytest.approx(-0.5 / (s.roll_drag_1_s * s.roll_speed_m_s))  # FLU: roll > 0 flies left
    roll, pitch = ardrone_tilt_commands((0.0, 0.3, 0.0), (0.0, 0.0, 0.0), math.pi / 2, 0.0, s)
    assert (roll, pitch) == pytest.approx((0.0, 0.3 / (s.pitch_drag_1_s * s.pitch_speed_m_s)), abs=1e-12)


def test_the_ardrone_inverse_holds_a_speed_with_its_drag_tilt_and_turns_it_with_the_yaw():
    s = VehicleScales()
    # flying north at 1 m/s, facing north, no acceleration wanted: the tilt that holds 1 m/s
    roll, pitch = ardrone_tilt_commands((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), math.pi / 2, 0.0, s)
    assert (roll, pitch) == pytest.approx((0.0, 1.0 / s.pitch_speed_m_s), abs=1e-12)
    # the same while yawing left at 0.5 rad/s: the model's body speeds turn with the body, so a roll
    # to the right (negative) keeps the velocity pointing north
    roll, _ = ardrone_tilt_commands((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), math.pi / 2, 0.5, s)
    assert roll == pytest.approx(-0.5 / (s.roll_drag_1_s * s.roll_speed_m_s))


def test_the_law_on_a_still_target_is_the_papers_field_and_heading_law():
    law, scales = LawParams(), VehicleScales()
    pl = PreviewLaw(law, PreviewParams(), scales)
    ref = Reference((1.0, 2.0, 1.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = pl.step(0.0, (0.0, 0.5, 1.0), (0.0, 0.0, 0.0), 0.3, ref)
    paper = track((0.0, 0.5, 1.0), 0.3, (1.0, 2.0, 1.5), (0.0, 0.0, 0.0), law, scales)
    assert out.v_cmd_enu_m_s == paper.v_cmd_enu_m_s
    assert out.commands.yaw_rate == paper.commands.yaw_rate and out.commands.vertical == paper.commands.vertical
    assert out.velocity == paper.velocity
    assert out.commands.pitch != paper.commands.pitch  # the inverse's tilt, not eq. 18's


def test_the_reference_is_kept_inside_the_fence():
    law = PreviewLaw(LawParams(), PreviewParams(), VehicleScales(), Fence(radius_m=5.0).at(0.0, 0.0))
    from apf_gcs.core.preview import fenced

    ref = fenced(Reference((10.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.3, 0.0, 0.0)), law.fence)
    assert ref.position_enu_m == pytest.approx((5.0, 0.0, 1.0))
    assert ref.velocity_enu_m_s[0] <= 0.0 and ref.accel_enu_m_s2 == (0.0, 0.0, 0.0)


class _Feed(TargetBase):
    """A feed target: a sample, no look-ahead."""

    name = "feed"

    def sample(self, vehicle_time_s, now_mono_s):
        return TargetSample((vehicle_time_s, 0.0, 1.0), (1.0, 0.0, 0.0))


def _law_at(target, t_s, drone_enu_m, drone_vel_enu_m_s, yaw_enu_rad):
    """The law's output in a flight's setpoint stream, tracking ``target`` from this state."""
    f = Flight(FlightConfig(law_name="preview"), target, 100.0)
    f.stream.start_tracking(ARDUPILOT, None, 0)
    f.v.position_enu_m, f.v.steer_velocity_enu_m_s, f.v.yaw_enu_rad = drone_enu_m, drone_vel_enu_m_s, yaw_enu_rad
    return f.stream.track(int(t_s * 1000), t_s, target.sample(t_s, 0.0), target.lookahead)


def test_a_flight_looks_ahead_on_a_mission_and_not_on_a_feed():
    traj = compile_mission({"start_m": [0, 0, 1], "speed_m_s": 1.0, "start_delay_s": 0,
                            "path": [{"polyline": {"points_m": [[10, 0], [10, 10]]}}]})
    mission = Offset(MissionTarget(traj), (0.0, 0.0, 2.5))
    mission.start(0.0)
    out = _law_at(mission, 9.8, (9.8, 0.0, 3.5), (1.0, 0.0, 0.0), 0.0)
    assert out.v_target_enu_m_s[1] > 0.05  # the corner at 10 s is already being turned
    feed = _Feed()
    assert feed.lookahead is None  # (TargetBase's: no future known)
    out = _law_at(feed, 9.8, (9.8, 0.0, 1.0), (1.0, 0.0, 0.0), 0.0)
    assert out.v_target_enu_m_s == (1.0, 0.0, 0.0)  # the sample's own velocity
    assert Offset(feed, (0.0, 0.0, 1.0)).lookahead is None  # shifted, a feed's is still none


@pytest.fixture(scope="module")
def both_laws():
    out = {}
    for name in PAPER_MISSIONS:
        traj = load_mission(MISSION_DIR / f"{name}.yaml")
        out[name] = (simulate(traj).metrics, simulate(traj, law="preview").metrics)
    return out


@pytest.mark.parametrize("mission", PAPER_MISSIONS)
def test_offline_the_preview_law_halves_the_rms_and_cuts_the_peak_by_a_third(both_laws, mission):
    paper, preview = both_laws[mission]
    assert preview.rms_error_m <= 0.5 * paper.rms_error_m, (preview.rms_error_m, paper.rms_error_m)
    assert preview.max_horizontal_error_m <= 0.7 * paper.max_horizontal_error_m


def test_offline_the_rectangles_corner_peaks_stay_within_35_cm(both_laws):
    assert both_laws["rectangle"][1].max_horizontal_error_m <= 0.35


def test_a_feed_with_noise_is_tracked_from_its_past_and_better_than_the_paper():
    traj = load_mission(MISSION_DIR / "rectangle.yaml")
    d = Disturbances(target_noise_m=0.02, seed=3)
    paper, preview = simulate(traj, disturbances=d).metrics, simulate(traj, law="preview", disturbances=d).metrics
    assert preview.rms_error_m < 0.5 * paper.rms_error_m
    # no look-ahead on a measured target: its corners are worse than the mission's
    assert preview.max_horizontal_error_m > simulate(traj, law="preview").metrics.max_horizontal_error_m


def test_telemetry_loss_holds_the_last_command_and_logs_only_what_was_seen():
    traj = load_mission(MISSION_DIR / "circle.yaml")
    full = simulate(traj, law="preview")
    lossy = simulate(traj, law="preview", disturbances=Disturbances(telemetry_loss=0.2, seed=1))
    assert 0.75 * len(full.log) < len(lossy.log) < 0.85 * len(full.log)
    assert lossy.metrics.rms_error_m < 2 * full.metrics.rms_error_m


def test_wind_pushes_the_drone_and_the_law_fights_back():
    traj = load_mission(MISSION_DIR / "circle.yaml")
    calm = simulate(traj, law="preview").metrics
    windy = simulate(traj, law="preview", disturbances=Disturbances(wind_m_s=1.0, wind_from_deg=90)).metrics
    assert calm.rms_error_m < windy.rms_error_m < 0.3


@pytest.mark.parametrize("bad", [dict(lookahead_s=-1), dict(k_v_1_s=math.nan), dict(lookahead_s=11),
                                 dict(accel_tau_s=math.inf)])
def test_bad_preview_params_are_refused(bad):
    with pytest.raises(ValueError):
        PreviewParams(**bad)


@pytest.mark.parametrize("bad", [dict(wind_m_s=-1), dict(telemetry_loss=1.0), dict(target_noise_m=math.nan)])
def test_bad_disturbances_are_refused(bad):
    with pytest.raises(ValueError):
        Disturbances(**bad)
