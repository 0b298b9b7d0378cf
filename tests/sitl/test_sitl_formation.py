"""Formations against the real autopilots, from a cold boot: each SITL its own instance, system id and
home (so its own local frame: apf-gcs aligns them from their HOME_POSITIONs), one ``apf-gcs formation``
flying them all. Judged by the formation's summary (its world frame) and by the simulators' own truth:
the nearest two vehicles, airborne. The whole 200 s missions: benchmarks/studies/formation.py."""

import pytest

from apf_gcs.testing.formation_flights import fly_formation, spread_m
from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# PX4 in real time: two SIH instances and apf-gcs share two cores, and at 2 a busy moment stalled the
# setpoints past PX4's offboard timeout (it failed safe to POSCTL in 3 of 4 whole missions)
SPEEDUP = {"ardupilot": 5, "px4": 1}
DURATION_S = {"ardupilot": 70, "px4": 45}  # (PX4's: the target's first lobe, to the crossing at 38 s)
INSTANCES = {"ardupilot": [11, 12, 13], "px4": [3, 4]}  # PX4's systems 4 and 5
MISSIONS = {"ardupilot": "figure_eight_three", "px4": "figure_eight_two"}
# the estimate's horizontal error against the truth, RMS, at most (a vehicle's origin placed 2 m off, or its
# axes swapped, is metres). Flown: ArduCopter 0.02-0.03 m (its SITL's GPS is exact; the truth and the
# estimate are paired by arrival, within 30 ms of wall time), PX4 SIH 0.36-0.37 m (its README: 0.26-0.31)
ESTIMATE_RMS_M = {"ardupilot": 0.15, "px4": 0.6}
SPREAD_M = {"ardupilot": (4.0, 0.05), "px4": (3.0, 0.8)}  # the homes' spread, and how far off it may be found


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_formation_flies_the_figure_eight_keeping_every_vehicle_apart_in_the_truth(tmp_path, kind, need_sitl):
    need_sitl(kind)
    f = fly_formation(kind, MISSION_DIR / f"{MISSIONS[kind]}.yaml", INSTANCES[kind], SPEEDUP[kind], tmp_path,
                      "--duration", str(DURATION_S[kind]), "--alt-offset", str(SITL_ALT_OFFSET_M[kind]))
    s = f.summary
    assert f.rc == 0 and s["end_reason"] == "formation complete", f.err
    n = len(INSTANCES[kind])
    assert [v["exit_code"] for v in s["per_vehicle"]] == [0] * n and s["lost"] == [], s["per_vehicle"]
    # the frames the hub aligned: 4 m apart (ArduCopter's origins are its exact homes) and 3 m (PX4's come
    # from its GPS fix: 0.1-0.6 m off)
    assert abs(spread_m(s) - SPREAD_M[kind][0]) <= SPREAD_M[kind][1], s["origins_enu_m"]
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    assert f.truth_samples > 100 and f.truth_min_separation_m >= 0.8, (f.truth_samples, f.truth_min_separation_m)
    # every vehicle's estimate, placed in the world frame at the origin the hub found for it, lies on its truth
    errors = f.estimate_error_m(s)
    print("estimate's error against the truth, RMS / max per vehicle (m):", errors)
    assert all(len(x) > 100 for x in f.truth_less_estimate_m) and all(rms <= ESTIMATE_RMS_M[kind] for rms, _ in errors)
    if kind == "ardupilot":  # the goal is 0.15 m on the whole mission (the study); a busy machine flies worse
        assert all(r is not None and r <= 0.25 for r in s["slot_rms_m"]), s["slot_rms_m"]
