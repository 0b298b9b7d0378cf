"""Mission files: the paper's timeline, every segment kind, and bad files."""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from numpy.testing import assert_allclose

from apf_gcs.core.errors import MissionError
from apf_gcs.core.mission import compile_mission, load_mission

MISSION_DIR = Path(__file__).resolve().parents[2] / "missions"
SHAPES = ["rectangle", "triangle", "circle", "figure_eight"]


@pytest.mark.parametrize("name", SHAPES)
def test_paper_timeline(name):
    traj = load_mission(MISSION_DIR / f"{name}.yaml")
    assert traj.at(0.0)[0] == (0.5, 0.5, 0.5)
    assert traj.drone_start_m == (0.0, 0.0, 0.0)
    assert traj.at(19.99) == ((0.5, 0.5, 0.5), (0.0, 0.0, 0.0))  # still until t = 20 s
    for t in (25.0, 41.3, 77.7, 150.2):
        assert math.hypot(*traj.at(t)[1][:2]) == pytest.approx(0.7)  # 0.7 m/s while moving
    assert traj.at(59.99)[0][2] == pytest.approx(0.5)
    assert traj.at(60.0)[0][2] == pytest.approx(1.0)  # +0.5 m at t = 60 s
    assert traj.duration_s == 200


@pytest.mark.parametrize("name", SHAPES)
def test_velocity_is_the_derivative_of_position(name):
    traj = load_mission(MISSION_DIR / f"{name}.yaml")
    h = 1e-5
    for t in [20.5 + 1.37 * k for k in range(120)]:
        if t + h >= traj.path_end_s or any(abs(t - s) < 2 * h for s in traj.starts_s) or abs(t - 60) < 2 * h:
            continue
        num = [(a - b) / (2 * h) for a, b in zip(traj.at(t + h)[0], traj.at(t - h)[0], strict=True)]
        assert_allclose(num, traj.at(t)[1], atol=1e-6)


def test_figure_eight_crosses_itself_at_its_centre_with_constant_speed():
    traj = load_mission(MISSION_DIR / "figure_eight.yaml")
    lobe = 2 * math.pi * 2.0 / 0.7
    assert_allclose(traj.at(20.0 + lobe)[0][:2], (0.5, 0.5), atol=1e-9)  # after the east lobe
    east = traj.at(20.0 + lobe / 2)[0]
    west = traj.at(20.0 + 1.5 * lobe)[0]
    assert east[0] == pytest.approx(4.5) and west[0] == pytest.approx(-3.5)


def doc(**over):
    base = {"start_m": [0, 0, 1], "speed_m_s": 1.0, "path": [{"line": {"to_m": [3, 4]}}]}
    base.update(over)
    return base


def test_segments_arcs_holds_steps_climbs_and_repeat():
    traj = compile_mission(doc(start_delay_s=1, repeat=2, path=[
        {"line": {"to_m": [2, 0]}},
        {"arc": {"center_m": [2, 1], "angle_deg": 90}},  # ends at (3, 1)
        {"hold": {"duration_s": 2}},
        {"climb": {"dz_m": 1.0, "speed_m_s": 0.5}},
        {"step": {"dz_m": -2.0}},
        {"line": {"to_m": [0, 0, 1]}},
    ]))
    assert traj.at(3.0)[0] == pytest.approx((2.0, 0.0, 1.0))
    t_arc_end = 3.0 + (math.pi / 2)
    assert_allclose(traj.at(t_arc_end)[0], (3.0, 1.0, 1.0), atol=1e-9)
    assert traj.at(t_arc_end + 1.0) == ((3.0, 1.0, 1.0), (0.0, 0.0, 0.0))  # holding
    assert_allclose(traj.at(t_arc_end + 2.0 + 1.0)[1], (0, 0, 0.5), atol=1e-12)  # climbing
    # after the climb (to z = 2) the step drops to z = 0, then the line goes back up to z = 1
    assert traj.at(t_arc_end + 4.0 + 1e-9)[0][2] == pytest.approx(0.0, abs=1e-6)
    once = compile_mission(doc(path=doc()["path"]))
    assert len(traj.pieces) == 2 * 5 and len(once.pieces) == 1


def test_a_circle_clockwise_goes_the_other_way():
    ccw = compile_mission(doc(path=[{"circle": {"center_m": [0, 1]}}]))
    cw = compile_mission(doc(path=[{"circle": {"center_m": [0, 1], "clockwise": True}}]))
    assert ccw.at(0.1)[1][0] > 0 > cw.at(0.1)[1][0]
    assert ccw.path_end_s == pytest.approx(2 * math.pi)


def test_recorded_csv_is_played_relative_to_its_start(tmp_path):
    (tmp_path / "track.csv").write_text("t,x,y,z\n10,0,0,1\n12,2,0,1\n13,2,1,2\n")
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc(start_delay_s=5, path=[{"recorded": {"file": "track.csv"}}])))
    traj = load_mission(tmp_path / "m.yaml")
    assert traj.at(6.0) == ((1.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    assert traj.at(7.5) == ((2.0, 0.5, 1.5), (0.0, 1.0, 1.0))
    assert traj.at(100.0)[0] == (2.0, 1.0, 2.0)


BAD = [
    (doc(speeed_m_s=1), "speeed_m_s: unknown key"),
    (doc(path=[{"line": {"to_m": [1, 2], "sped": 1}}]), "path[0].line.sped: unknown key"),
    (doc(speed_m_s="fast"), "speed_m_s: must be a number, got text ('fast')"),
    (doc(repeat=1.5), "repeat: must be a whole number"),
    (doc(path=[{"line": {"to_m": [1, 2], "speed_m_s": -0.7}}]), "path[0].line.speed_m_s: must be > 0, got -0.7"),
    (doc(path=[{"polyline": {"points_m": [[1, 2]]}}]),
     "path[0].polyline.points_m: needs at least two waypoints, got 1"),
    (doc(start_m=[0, float("nan"), 1]), "start_m[1]: must be finite, got nan"),
    (doc(duration_s=float("inf")), "duration_s: must be finite, got inf"),
    (doc(path=[{"spiral": {}}]), "path[0].spiral: unknown segment"),
    (doc(path={"line": {}}), "path: must be a list"),
    (doc(path=[{"line": {}}]), "path[0].line.to_m: missing"),
    (doc(start_m=[1, 2]), "start_m: must be a list [x, y, z]"),
    ({"path": []}, "start_m: missing"),
    ([1, 2], "must be a mapping"),
    (doc(altitude_steps=[{"at_s": 60}]), "altitude_steps[0].dz_m: missing"),
    (doc(path=[{"arc": {"center_m": [0, 0], "angle_deg": 90}}]), "path[0].arc.center_m: the arc's centre"),
]


@pytest.mark.parametrize(("mission", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_missions_name_the_key_and_the_reason(mission, message):
    with pytest.raises(MissionError) as exc:
        compile_mission(mission, "bad.yaml")
    assert str(exc.value).startswith("bad.yaml: ")
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(("rows", "message"), [
    ("t,x,y,z\n0,0,0,1\n", "needs at least two samples, got 1"),
    ("0,0,0,1\n1,0,0\n", "line 2: expected 4 columns"),
    ("0,0,0,1\n1,0,nan,1\n", "line 2: not a plain number: 'nan'"),
    ("0,0,0,1\n1_000,0,0,1\n", "line 2: not a plain number: '1_000'"),
    ("0,0,0,1\n1,1e6,0,1\n", "line 2: a value out of range"),
    ("0,0,0,1\n0,1,0,1\n", "line 2: time 0 does not increase"),
    ("0,0,0,1\n1,a,0,1\n", "line 2: not a plain number: 'a'"),
])
def test_bad_recorded_csv_names_the_file_and_line(tmp_path, rows, message):
    (tmp_path / "t.csv").write_text(rows)
    with pytest.raises(MissionError, match="path\\[0\\].recorded.file: t.csv") as exc:
        compile_mission(doc(path=[{"recorded": {"file": "t.csv"}}]), "m.yaml", tmp_path)
    assert message in str(exc.value)


def test_missing_recorded_csv(tmp_path):
    with pytest.raises(MissionError, match="cannot read gone.csv"):
        compile_mission(doc(path=[{"recorded": {"file": "gone.csv"}}]), "m.yaml", tmp_path)


@pytest.mark.parametrize(("text", "message"), [
    (None, "no such file"),
    ("start_m: [0, 0\n", "invalid YAML"),
    ("speed_m_s: -1\nstart_m: [0, 0, 0]\n", "speed_m_s: must be > 0, got -1"),
    ("start_m: [0, 0, .nan]\n", "start_m[2]: must be finite"),
])
def test_cli_reports_a_bad_file_in_one_line_with_exit_code_2(tmp_path, text, message):
    path = tmp_path / "m.yaml"
    if text is not None:
        path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", str(path), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and str(path) in r.stderr and message in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(("text", "message"), [
    ("start_m: [0, 0, 1]\nrepeat: 1000000\npath: [{hold: {duration_s: 1}}]", "repeat: must be in 1..1000"),
    ("start_m: [0, 0, 1]\nrepeat: 1e9\n", "repeat: must be a whole number"),
    ("start_m: [0, 0, 1]\nspeed_m_s: 5.0e-324\n", "speed_m_s: must be in 0.001..100 m/s"),
    ("start_m: [0, 0, 1]\npath: [{circle: {center_m: [1.0e-320, 0]}}]", "the arc's centre is where the target"),
    ("start_m: [" + "9" * 400 + ", 0, 1]\n", "start_m[0]: must be at most 100000 in size, got a number of 400 digits"),
    ("start_m: [" + "9" * 4301 + ", 0, 1]\n", "invalid YAML"),
    ("start_m: " + "[" * 5000 + "\n", "invalid YAML"),
    ("start_m: [0, 0, 1]\npath: [{circle: {center_m: [1, 0], turns: 999}}, {circle: {center_m: [1, 0], turns: 999}}]"
     "\nrepeat: 1000", "the path is too long"),
    ("start_m: [0, 0, 1]\nduration_s: .inf\n", "duration_s: must be finite"),
])
def test_every_numeric_edge_is_a_one_line_mission_error(tmp_path, text, message):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_only_bounded_regular_files_are_read(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    for path, message in ((fifo, "not a regular file"), (Path("/dev/zero"), "not a regular file"),
                          (tmp_path, "not a regular file")):
        with pytest.raises(MissionError, match=message):
            load_mission(path)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# " + b"x" * (1 << 20) + b"\nstart_m: [0, 0, 1]\n")
    with pytest.raises(MissionError, match="larger than 1 MB"):
        load_mission(big)
    with pytest.raises(MissionError, match="recorded.file: cannot read zero: not a regular file"):
        os.symlink("/dev/zero", tmp_path / "zero")
        compile_mission(doc(path=[{"recorded": {"file": "zero"}}]), "m.yaml", tmp_path)


def test_that_a_packaged_mission_is_found_by_name_from_anywhere(tmp_path, monkeypatch):
    from apf_gcs.core.mission import find_mission, packaged_missions

    monkeypatch.chdir(tmp_path)
    assert set(packaged_missions()) >= {"rectangle", "triangle", "circle", "figure_eight", "circle_target"}
    assert load_mission("circle").name == "circle"
    assert find_mission("circle") == packaged_missions()["circle"]
    with pytest.raises(MissionError, match="nope: no such file, nor a packaged mission \\(packaged: circle"):
        load_mission("nope")
    with pytest.raises(MissionError, match="no such file"):
        load_mission("nope.yaml")
