"""The offline closed loop against the paper's bands, and its command line."""

import csv
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from apf_gcs.core.law import LawParams
from apf_gcs.core.mission import load_mission
from apf_gcs.core.metrics import COL, LOG_COLUMNS
from apf_gcs.tools.offline import simulate, simulate_batch

MISSION_DIR = Path(__file__).resolve().parents[2] / "missions"


@pytest.fixture(scope="module")
def runs():
    return {name: simulate(load_mission(MISSION_DIR / f"{name}.yaml")) for name in ("rectangle", "circle")}


def steady_errors(res, skip_after_step_s=10.0):
    """Errors while tracking, leaving out the 10 s that follow the altitude step."""
    t, err = res.log[:, COL["t_s"]], res.log[:, COL["error_m"]]
    keep = (t >= 30.0) & ~((t >= 60.0) & (t < 60.0 + skip_after_step_s))
    return err[keep]


def test_rectangle_stays_inside_the_papers_band(runs):
    # Paper: steady error below 0.2-0.5 m; above 1 m only in turns of 90 degrees or more.
    res = runs["rectangle"]
    err = steady_errors(res)
    assert np.median(err) < 0.5
    assert res.metrics.rms_error_m < 0.5
    assert res.metrics.max_error_m < 1.5


def test_circle_stays_inside_the_papers_band(runs):
    res = runs["circle"]
    err = steady_errors(res)
    assert np.percentile(err, 95) < 0.2  # no sharp turns on a circle
    assert res.metrics.max_horizontal_error_m < 1.0


def test_the_altitude_step_is_tracked(runs):
    log = runs["circle"].log
    t = log[:, COL["t_s"]]
    dz = log[:, COL["drone_u_m"]] - log[:, COL["target_u_m"]]
    assert dz[(t > 59.0) & (t < 60.0)].max() < 0.05
    assert abs(dz[np.searchsorted(t, 60.0)]) > 0.45
    assert np.abs(dz[(t > 66.0) & (t < 80.0)]).max() < 0.05


def test_infinite_dead_zone_flies_exactly_like_v_max_zero():
    traj = load_mission(MISSION_DIR / "circle.yaml")
    a = simulate(traj, LawParams(dead_zone_m=math.inf))
    b = simulate(traj, LawParams(v_max_m_s=0.0))
    assert np.array_equal(a.log[:, :COL["v_e_m_s"]], b.log[:, :COL["v_e_m_s"]])
    assert a.metrics.rms_error_m > 1.0  # the error is never reduced


def test_batch_runs_equal_single_runs():
    traj = load_mission(MISSION_DIR / "triangle.yaml")
    params = [LawParams(), replace(LawParams(), v_max_m_s=0.7, k_yaw=0.5), LawParams(dead_zone_m=0.3, k_vh=0.5)]
    batch = simulate_batch(traj, params)
    for i, p in enumerate(params):
        single = simulate(traj, p)
        np.testing.assert_allclose(batch.error_m[i], single.log[:, COL["error_m"]], atol=1e-9)
        assert batch.metrics(i).rms_error_m == pytest.approx(single.metrics.rms_error_m, rel=1e-9)


# The offline loop's metrics, pinned: (RMS, p95, max, max horizontal, vertical RMS) in m, with
# the paper's defaults. A change of the law, the model or the missions must update them knowingly.
GOLDEN = {
    ("rectangle", "attitude"): (0.4185826884173229, 0.6587322196727379, 0.6941847996699352, 0.6829059254931126,
                                0.022536609298651342),
    ("rectangle", "velocity"): (0.19495074066554743, 0.3916168811183, 0.5213816592233391, 0.43677608788438443,
                                0.02253660929865137),
    ("triangle", "attitude"): (0.5323417785527057, 0.850244908745808, 0.9030961026324537, 0.9030961026324537,
                               0.022536609298651342),
    ("triangle", "velocity"): (0.2381281562645415, 0.5321194758021134, 0.5653622815299207, 0.5653622815282994,
                               0.02253660929865137),
    ("circle", "attitude"): (0.07481543664737265, 0.11692035942962967, 0.5000001299589277, 0.4674672179409888,
                             0.022536609298651342),
    ("circle", "velocity"): (0.05028422847765016, 0.050681987739566885, 0.5000026735115752, 0.3738447238818311,
                             0.02253660929865137),
    ("figure_eight", "attitude"): (0.14458324132130718, 0.3017141677506066, 0.5997155267224288, 0.5997155267224288,
                                   0.022536609298651342),
    ("figure_eight", "velocity"): (0.06070291238064202, 0.14352674391213285, 0.5013831597289962,
                                   0.3378297183175723, 0.02253660929865137),
}


@pytest.mark.parametrize(("mission", "output"), sorted(GOLDEN))
def test_the_offline_metrics_are_the_golden_ones(mission, output):
    m = simulate(load_mission(MISSION_DIR / f"{mission}.yaml"), output=output).metrics
    got = (m.rms_error_m, m.p95_error_m, m.max_error_m, m.max_horizontal_error_m, m.rms_vertical_error_m)
    assert got == pytest.approx(GOLDEN[(mission, output)], rel=1e-9)


def test_the_loop_is_deterministic():
    traj = load_mission(MISSION_DIR / "figure_eight.yaml")
    assert np.array_equal(simulate(traj).log, simulate(traj).log)


@pytest.mark.parametrize("period", [0.065, 0.01])
def test_stable_from_15_to_100_hz(period):
    res = simulate(load_mission(MISSION_DIR / "circle.yaml"), control_period_s=period, model_step_s=0.005)
    assert res.metrics.rms_error_m < 0.3


def test_simulate_command_writes_csv_png_and_json(tmp_path):
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", str(MISSION_DIR / "circle.yaml"), "--json",
                        "--out", str(tmp_path), "--k-yaw", "0.5", "--control-period", "0.05"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    for key in ("rms_error_m", "p95_error_m", "max_error_m", "max_horizontal_error_m", "duration_s", "steps"):
        assert isinstance(summary[key], (int, float))
    # the metrics window: from the start delay (20 s) to the end; the log: all of it
    assert summary["steps"] == 4001 and (summary["window_from_s"], summary["window_to_s"]) == (20.0, 200.0)
    assert summary["duration_s"] == 180.0
    with open(summary["csv"], newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == LOG_COLUMNS and len(rows) == 4002
    assert Path(summary["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("flags", [["--v-max", "nan"], ["--k-yaw", "-1"], ["--dead-zone", "-inf"],
                                   ["--control-period", "0.033"], ["--bogus"], ["--law", "magic"],
                                   ["--lookahead", "11"], ["--telemetry-loss", "1"], ["--wind", "inf"],
                                   ["--wind-from", "400"], ["--target-noise", "-0.1"]])
def test_bad_flags_give_one_line_and_exit_2(tmp_path, flags):
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", str(MISSION_DIR / "circle.yaml"),
                        "--out", str(tmp_path), *flags], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_a_target_leaving_the_fence_is_tracked_at_its_edge_and_the_drone_stays_inside():
    from apf_gcs.core.fence import Fence
    from apf_gcs.core.mission import compile_mission

    # the target flies 200 m east and climbs to 60 m: far out of a 20 m, 0.2..10 m fence
    traj = compile_mission({"start_m": [1.0, 0.0, 1.0], "start_delay_s": 2.0, "speed_m_s": 1.5,
                            "path": [{"line": {"to_m": [200.0, 0.0, 60.0]}}], "duration_s": 160.0})
    fence = Fence(radius_m=20.0, alt_min_m=0.2, alt_max_m=10.0)
    free = simulate(traj, output="velocity").log
    fenced = simulate(traj, output="velocity", fence=fence).log
    e, n, u = (COL[c] for c in ("drone_e_m", "drone_n_m", "drone_u_m"))
    assert free[:, e].max() > 150  # without a fence it follows the target away
    r = np.hypot(fenced[:, e], fenced[:, n])
    assert r.max() < 20.0 + 0.3 and fenced[:, u].max() < 10.0 + 0.3  # inside, up to the overshoot
    assert r[-200:].min() > 19.0  # and waiting at the edge nearest the target
    # the same offline in the paper's attitude output
    att = simulate(traj, output="attitude", fence=fence).log
    assert np.hypot(att[:, e], att[:, n]).max() < 20.0 + 0.6 and att[:, u].max() < 10.0 + 0.3


def test_the_fence_moves_a_target_to_its_nearest_point_and_keeps_only_the_velocity_along_it():
    from apf_gcs.core.fence import Fence

    f = Fence(center_e_m=1.0, center_n_m=2.0, radius_m=10.0, alt_min_m=0.5, alt_max_m=5.0)
    p, v, moved = f.clamp((31.0, 2.0, 9.0), (1.0, 0.5, 2.0))  # 30 m east of the centre, above the ceiling
    assert moved and p == pytest.approx((11.0, 2.0, 5.0)) and v == pytest.approx((0.0, 0.5, 0.0))
    p, v, moved = f.clamp((1.0, -20.0, 0.0), (0.0, 1.0, -1.0))  # south, below the floor, coming back in
    assert moved and p == pytest.approx((1.0, -8.0, 0.5)) and v == pytest.approx((0.0, 1.0, 0.0))
    assert f.clamp((2.0, 3.0, 1.0), (1.0, 1.0, 1.0)) == ((2.0, 3.0, 1.0), (1.0, 1.0, 1.0), False)
    with pytest.raises(ValueError, match="min < max"):
        Fence(alt_min_m=5.0, alt_max_m=1.0)


def test_a_metrics_window_past_the_runs_end_is_said_and_the_whole_run_measured():
    from apf_gcs.core.metrics import metrics, window_warning

    log = simulate(load_mission(MISSION_DIR / "circle.yaml"), output="velocity").log
    short = log[log[:, COL["t_s"]] <= 5.0]  # a 5 s run of a mission whose target starts at 20 s
    m = metrics(short, 20.0)
    assert (m.window_from_s, m.window_to_s, m.duration_s) == (0.0, 5.0, 5.0)
    assert "the metrics window from 20 s is past the run's end (5 s)" in window_warning(m, 20.0)
    assert window_warning(metrics(log, 20.0), 20.0) is None


def test_simulate_takes_the_law_and_the_disturbances_from_flags(tmp_path):
    base = [sys.executable, "-m", "apf_gcs", "simulate", str(MISSION_DIR / "circle.yaml"), "--json", "--law", "preview"]
    calm = subprocess.run([*base, "--out", str(tmp_path / "a")], capture_output=True, text=True, timeout=120)
    windy = subprocess.run([*base, "--out", str(tmp_path / "b"), "--wind", "1", "--wind-from", "90", "--gust", "0.3",
                            "--target-noise", "0.02", "--telemetry-loss", "0.1", "--disturbance-seed", "3"],
                           capture_output=True, text=True, timeout=120)
    assert calm.returncode == windy.returncode == 0, windy.stderr
    a, b = json.loads(calm.stdout), json.loads(windy.stdout)
    ref = simulate(load_mission(MISSION_DIR / "circle.yaml"), law="preview").metrics
    assert a["rms_error_m"] == pytest.approx(ref.rms_error_m, rel=1e-12)
    assert b["rms_error_m"] > a["rms_error_m"]
    assert b["steps"] < a["steps"]  # a tenth of the periods lost: not logged
