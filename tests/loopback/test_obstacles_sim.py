"""A mission with an obstacle on its path, flown against apf-sim: the flight goes round it, never
inside its margin, and says so in its summary; the figure draws it."""

import pytest

from apf_gcs.core.mission import load_mission
from apf_gcs.testing.procs import MISSION_DIR, finish, gcs

pytestmark = pytest.mark.integration


def test_that_a_flight_goes_round_a_pole_on_its_path_and_reports_its_clearance(tmp_path):
    path = MISSION_DIR / "circle_pole.yaml"
    rc, summary, err = finish(gcs("--mission", str(path), "--speedup", "20", "--duration", "60", log_dir=tmp_path))
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    seen = summary["obstacles"]
    assert seen["count"] == len(load_mission(path).obstacles) == 1
    # the target drove through the pole at t = 27 s and 54 s: the filter acted, the margin held
    assert seen["filtered_setpoints"] > 0 and seen["setpoints"] > 1000, seen
    assert seen["min_clearance_m"] >= 0.0 and seen["inside_margin_s"] == 0.0, seen
    assert (tmp_path / "circle_pole.png").stat().st_size > 10_000
