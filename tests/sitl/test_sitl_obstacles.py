"""An obstacle on the circle's path, against the real autopilots from a cold boot: the target
drives through a pole, and the vehicle goes round it. Judged on the simulator's truth (ArduCopter's
SIM_STATE, PX4 SIH's HIL_STATE_QUATERNION), not only on the estimate apf-gcs flew on. The tracking
away from the pole against the same path without it: benchmarks/studies/obstacles.py --sitl (its
figures are in docs/obstacles.md; a test holds a looser bound, a busy machine flies worse)."""

import pytest

from apf_gcs.testing.obstacle_flights import fly

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# ArduCopter at 3: at 10, beside the other worker's tests (17 % of its periods late, 0.9 s on one setpoint: under
# the schedule's bounds then), it went 0.78 m into the margin, twice in the suite's runs; at 5, beside a fresh
# clone's suite, 0.14 m for 0.9 s (exit 12; 0.28 m in the truth)
# PX4 at 3, not 5: at 5, beside a fresh clone's suite, it went 0.28 m into the margin for 0.9 s (exit 12), its
# tracking away from the pole 1.06 m RMS
SPEEDUP = {"ardupilot": 3, "px4": 3}
INSTANCE = 9
# PX4 SIH's estimate is 0.26-0.31 m RMS off its truth (its README), and its ESTIMATOR_STATUS says so
# (pos_horiz_accuracy 0.28-0.30 m in flight): the margin grows by twice that, and the truth keeps the margin
# itself (flown: 0.41-0.94 m clear; with the pad off, 0.03-0.14 m inside, 3 of 3). ArduCopter reports no
# accuracy in metres: no pad (its estimate is 0.02-0.03 m off)
PADDED = {"ardupilot": False, "px4": True}


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_that_the_vehicle_goes_round_a_pole_on_the_circle_and_keeps_its_margin_in_the_truth(tmp_path, kind,
                                                                                             need_sitl):
    """The margin grown by the estimate's own accuracy where the autopilot reports it (PX4) is kept in the
    truth; away from the pole, the tracking is what it was."""
    need_sitl(kind)
    f = fly(kind, tmp_path, "circle_pole", SPEEDUP[kind], INSTANCE, "--duration", "60")
    assert f.rc == 0 and f.summary["end_reason"] == "mission complete", f.err
    seen = f.summary["obstacles"]
    assert seen["filtered_setpoints"] > 0, seen  # the target drove through the pole twice
    assert seen["min_clearance_m"] >= 0.0 and seen["inside_margin_s"] == 0.0, seen
    assert f.truth_clearance_m >= 0.0, f.truth_clearance_m
    assert (seen["max_pad_m"] >= 0.3) if PADDED[kind] else (seen["max_pad_m"] == 0.0), seen
    assert len(f.truth_enu_m) > 100
    assert f.rms_away_m < 0.3, f.rms_away_m  # away from the pole it tracks (obstacle-free: 0.02-0.09 m)
