"""Formations against the real autopilots, from a cold boot: each SITL its own instance, system id and
home (so its own local frame: apf-gcs aligns them from their HOME_POSITIONs), one ``apf-gcs formation``
flying them all. Judged by the formation's summary (its world frame) and by the simulators' own truth:
the nearest two vehicles, airborne. The whole 200 s missions: benchmarks/studies/formation.py."""

import csv
import json
import math

import pytest

from apf_gcs.testing.formation_flights import flown_formation, fly_formation, spread_m
from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# PX4 in real time: two SIH instances and apf-gcs share two cores, and at 2 a busy moment stalled the
# setpoints past PX4's offboard timeout (it failed safe to POSCTL in 3 of 4 whole missions)
SPEEDUP = {"ardupilot": 3, "px4": 1}  # (ArduCopter at 5: a fresh clone's suite once flew slots 0.30, 0.34 m)
# the feed's flight: at 5, beside the other worker's tests, apf-gcs was held off the CPU for 0.12 s of wall time
# (0.6 s of vehicle time at full tilt, 2 m/s gained) and two vehicles came 0.70 m apart, against 1.0
FEED_SPEEDUP = 2  # (at 3, a fresh clone's suite once flew an outer slot 1.05 m RMS)
DURATION_S = {"ardupilot": 70, "px4": 20}  # (PX4's: in real time, most of the target's first lobe; the whole
# mission is benchmarks/studies/formation.py's)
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
    f = flown_formation(kind, MISSION_DIR / f"{MISSIONS[kind]}.yaml", INSTANCES[kind], SPEEDUP[kind], tmp_path,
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
    print("slot RMS per vehicle (m):", s["slot_rms_m"])
    # the goal is 0.15 m on the whole mission (the study). These 70 s weigh the departure more, and a busy
    # machine flies worse: the worst slot at speed-up 5 0.10-0.11 m quiet, 0.17 with two busy loops, 0.25 and 0.34
    # beside the suite; at 3, 0.14 quiet
    if kind == "ardupilot":
        assert all(r is not None and r <= 0.3 for r in s["slot_rms_m"]), s["slot_rms_m"]


def test_three_arducopters_follow_a_feeds_target_and_hold_when_it_goes_silent_then_end_exit_6(tmp_path, need_sitl,
                                                                                             udp_port):
    """A ground robot's positioning, as examples/lps_sender.py streams the mission's point (world frame, 20
    samples/s of its clock): the slots about its samples, the heading frame on its measured course. Once
    vehicle 1 has tracked 30 s the feed stops: every vehicle holds in its slot, then ends "target lost"."""
    import subprocess
    import sys

    from apf_gcs.testing.formation_flights import tracking_s
    from apf_gcs.testing.procs import ROOT

    need_sitl("ardupilot")
    mission = MISSION_DIR / "figure_eight_three.yaml"
    speedup = FEED_SPEEDUP
    sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(udp_port),
                               "--mission", str(mission), "--speedup", str(speedup), "--duration", "100000"])
    stopped_at_s = []

    def stop_the_feed_once_tracked():
        if not stopped_at_s and tracking_s(tmp_path / "vehicle-1" / "figure_eight_three.csv") >= 30.0:
            sender.kill()
            stopped_at_s.append(tracking_s(tmp_path / "vehicle-1" / "figure_eight_three.csv"))

    try:
        f = fly_formation("ardupilot", mission, [14, 15, 16], speedup, tmp_path,
                          "--target", f"lps:127.0.0.1:{udp_port}", "--end", "hold", "--target-lost-end", "5",
                          "--alt-offset", str(SITL_ALT_OFFSET_M["ardupilot"]), during=stop_the_feed_once_tracked)
    finally:
        sender.kill()
        sender.wait()
    s = f.summary
    assert stopped_at_s, "vehicle 1 never tracked 30 s of the feed"
    assert f.rc == 6 and s["end_reason"] == "target lost", (s.get("error"), f.err)
    assert [v["exit_code"] for v in s["per_vehicle"]] == [6, 6, 6], s["per_vehicle"]
    assert all(x["why"].startswith("target lost") for x in s["lost"]), s["lost"]  # no vehicle lost
    print("slot RMS (m):", s["slot_rms_m"], "nearest two:", s["min_separation_m"], "truth:",
          f.truth_min_separation_m, "accepted:", s["target_stats"]["accepted"], "errors:", f.estimate_error_m(s))
    assert s["target_stats"]["accepted"] > 200, s["target_stats"]
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    assert f.truth_samples > 100 and f.truth_min_separation_m >= 0.8, (f.truth_samples, f.truth_min_separation_m)
    # about a feed, without the mission's look-ahead: loopback's 0.06-0.14 m (apf-sim), a looser bound here
    assert all(r is not None and r <= 0.4 for r in s["slot_rms_m"]), s["slot_rms_m"]
    for k in (1, 2, 3):
        v = json.loads((tmp_path / f"vehicle-{k}" / "summary.json").read_text())
        assert v["end_reason"] == "target lost" and v["final_armed"] is True, (v["end_reason"], v["final_armed"])
        rows = list(csv.DictReader((tmp_path / f"vehicle-{k}" / "figure_eight_three.csv").open()))
        path = [(float(r["target_e_m"]), float(r["target_n_m"])) for r in rows]
        assert sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:], strict=True)) > 10.0  # it flew the eight
