"""A mission with an obstacle on its path, flown against apf-sim: the flight goes round it, never
inside its margin, and says so in its summary; the figure draws it. At speed-up 10, not 20: on a
loaded machine every millisecond of wall latency is that many times the vehicle's time (at 20 and
two busy cores, setpoints 0.7 s late were 14 s of the vehicle's: it flew on stale ones)."""

import subprocess
import sys

import pytest

from apf_gcs.core.mission import load_mission
from apf_gcs.testing.procs import MISSION_DIR, finish, gcs

pytestmark = pytest.mark.integration


def test_that_a_flight_goes_round_a_pole_on_its_path_and_reports_its_clearance(tmp_path):
    path = MISSION_DIR / "circle_pole.yaml"
    rc, summary, err = finish(gcs("--mission", str(path), "--speedup", "max", "--duration", "60", log_dir=tmp_path))
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    seen = summary["obstacles"]
    assert seen["count"] == len(load_mission(path).obstacles) == 1
    # the target drove through the pole at t = 27 s and 54 s: the filter acted, the margin held
    assert seen["filtered_setpoints"] > 0 and seen["setpoints"] > 1000, seen
    assert seen["min_clearance_m"] >= 0.0 and seen["inside_margin_s"] == 0.0, seen
    assert (tmp_path / "circle_pole.png").stat().st_size > 10_000


def test_that_a_flight_that_was_inside_a_margin_is_not_a_success(tmp_path):
    """The vehicle takes off beside a pole, inside its margin: the filter flies it out, but the flight
    ends with exit 12 and says so, and so does the same mission offline."""
    mission = tmp_path / "beside_a_pole.yaml"
    mission.write_text("start_m: [2, 0, 1]\nduration_s: 15\npath: [{hold: {duration_s: 15}}]\n"
                       "obstacles: [{cylinder: {center_m: [0.3, 0], radius_m: 0.1, margin_m: 0.5}}]\n")
    rc, summary, err = finish(gcs("--mission", str(mission), "--speedup", "max", log_dir=tmp_path / "flight"))
    assert rc == 12 and summary["exit_code"] == 12, err
    assert summary["end_reason"] == "mission complete" and "inside an obstacle's margin" in summary["error"]
    assert summary["obstacles"]["inside_margin_s"] > 0 and summary["obstacles"]["min_clearance_m"] < 0
    assert err.strip().splitlines()[-1].startswith("apf-gcs: error: the vehicle was inside an obstacle's margin")
    offline = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", str(mission), "--out",
                              str(tmp_path / "sim")], capture_output=True, text=True, timeout=120)
    assert offline.returncode == 12 and "inside an obstacle's margin" in offline.stderr, offline.stderr
