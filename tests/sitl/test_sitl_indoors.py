"""Flying without GPS, against the real autopilots, from a cold boot: the
simulator's GPS is off and the estimator is set up for external navigation by
the parameter files that docs/indoors.md gives (docs/params/). A motion-capture
stand-in (apf_gcs.testing.mocap) streams the simulator's own truth as the pose
feed: 30 Hz, 5 mm of noise, 20 ms late. apf-gcs forwards it to the autopilot
(``--vehicle-pose``), waits for the EKF to take it, arms and tracks; the
vehicle is measured against the truth, not only against its estimate."""

import re

import numpy as np
import pytest

from apf_gcs.testing.mocap import ORIGIN, MocapStandin, fly_indoors, fly_on_standin, indoor_params
from apf_gcs.testing.procs import finish, gcs
from apf_gcs.testing.relay import VisionWithheld
from apf_gcs.testing.sitl import Observer, start

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
# PX4 SIH at 3: at 5, beside the suite's other worker or two busy loops, the stand-ins' poses came late (a fresh
# clone's suite: exit 16, "the pose lags the climb by 1.25 s: a late feed", in the take-off) and its estimate
# jumped (the second stand-in's corner at 0.14-0.50 m in the truth, once exit 15); at 3, beside two busy loops,
# 0.118-0.158 m
SPEEDUP = {"ardupilot": 5, "px4": 3}
INSTANCE = 6


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_vehicle_without_gps_flies_a_mission_on_the_external_pose(tmp_path, kind, need_sitl, udp_port):
    need_sitl(kind)
    f = fly_indoors(kind, tmp_path, udp_port, SPEEDUP[kind], INSTANCE, "--duration", "45")  # the circle's first 25 s
    assert f.rc == 0, f.err
    assert f.summary["end_reason"] == "mission complete" and f.summary["pose_stats"]["accepted"] > 100, f.summary
    assert f.summary["flight_stats"]["pose_sent"] > 100
    assert f.summary["rms_error_m"] < 0.3, f.summary["rms_error_m"]
    # the estimate that apf-gcs flew on is where the vehicle really was
    assert f.apart_m, "the observer saw no LOCAL_POSITION_NED in flight"
    # (benchmarks/studies/indoors.py: median 0.02 m on ArduCopter, 0.10-0.12 m on PX4; p95 up to 0.30 m)
    assert np.median(f.apart_m) < 0.2 and np.percentile(f.apart_m, 95) < 0.5, (np.median(f.apart_m),
                                                                                np.percentile(f.apart_m, 95))


# the autopilot's own reaction on ArduCopter only: PX4 SIH did not act by itself within the 10 s (it held on, and
# apf-gcs's rule landed it, exit 11, as in its apf-gcs-first case)
@pytest.mark.parametrize(("kind", "first"), [("ardupilot", "apf-gcs"), ("ardupilot", "autopilot"), ("px4", "apf-gcs")])
def test_a_pose_feed_that_stops_in_flight_lands_the_vehicle_and_says_why(tmp_path, kind, first, need_sitl, udp_port):
    # the positioning system dies mid-track. apf-gcs's reaction: no sample for --pose-timeout (0.5 s), then
    # LAND where it is (exit 11). The autopilot's own (apf-gcs told to wait 10 s): ArduCopter's EKF failsafe
    # takes the vehicle, and apf-gcs ends as a takeover quoting it (exit 5). Either way the vehicle comes
    # down and is disarmed, and the simulator's truth says it is on the ground
    need_sitl(kind)
    flags = ("--pose-timeout", "10") if first == "autopilot" else ()
    f = fly_indoors(kind, tmp_path, udp_port, SPEEDUP[kind], INSTANCE, *flags, stop_after_rows=200)
    print(f"{kind}, {first} first: exit {f.rc}, {f.summary.get('end_reason')!r} ({f.summary.get('error')}); "
          f"disarmed {f.disarmed_after_s} s (wall) after the feed stopped, the truth {f.truth_up_m} m up; "
          f"modes {f.modes}")
    if first == "apf-gcs":
        assert f.rc == 11, f.err
        assert f.summary["end_reason"].startswith("vehicle pose lost: no sample from --vehicle-pose"), f.summary
    else:  # its EKF failsafe: LAND, MAV_STATE_CRITICAL
        assert f.rc == 5 and f.summary["end_reason"] == "pilot took over", f.err
    assert f.truth_up_m is not None and f.truth_up_m < 0.3, (f.truth_up_m, f.modes)


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_check_shows_whether_the_autopilot_is_set_up_for_an_external_position(tmp_path, kind, need_sitl, udp_port):
    # with the documented parameter file and the pose streaming: set up, and --check forwards the pose while it
    # listens, so the estimate takes it (never arming); with the stock parameters (a GPS vehicle): not, naming them
    need_sitl(kind)
    with start(kind, SPEEDUP[kind], INSTANCE, observer=True, params=indoor_params(kind)) as sitl:
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            mocap = MocapStandin(obs, kind, udp_port, SPEEDUP[kind])
            try:
                rc, summary, err = finish(gcs("--connect", sitl.connect, *sitl.failsafe_flags,
                                              "--sysid", str(sitl.sysid), "--check",
                                              "--vehicle-pose", f"lps:127.0.0.1:{udp_port}",
                                              f"--pose-origin={ORIGIN[kind]}", log_dir=tmp_path), timeout_s=120)
            finally:
                mocap.close()
            armed = obs.armed_ever
        finally:
            obs.close()
    rows = {r["item"]: r for r in summary["rows"]}
    assert rows["external navigation"]["state"] == "ok", rows["external navigation"]
    assert rows["vehicle pose"]["state"] == "ok", rows["vehicle pose"]  # the EKF took what --check forwarded
    assert not armed
    with start(kind, SPEEDUP[kind], INSTANCE) as sitl:
        rc, summary, err = finish(gcs("--connect", sitl.connect, *sitl.failsafe_flags,
                                      "--sysid", str(sitl.sysid), "--check",
                                      "--vehicle-pose", f"lps:127.0.0.1:{udp_port}", log_dir=tmp_path), timeout_s=120)
    rows = {r["item"]: r for r in summary["rows"]}
    assert rc == 4 and rows["external navigation"]["state"] == "NOT READY", rows["external navigation"]
    assert "not set up for an external position: set" in rows["external navigation"]["detail"]


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_pose_feed_a_second_late_is_found_in_the_take_off_and_lands_before_the_vehicle_strays(tmp_path, kind,
                                                                                                   need_sitl, udp_port):
    # every sample of the stand-in 1 s late (a queue that holds them back). On the ground it agrees with the
    # estimate, so the vehicle arms and climbs; the climb shows in the pose 1 s after the estimate, and apf-gcs
    # lands it there, before it has flown anywhere on the late pose
    need_sitl(kind)
    f = fly_indoors(kind, tmp_path, udp_port, SPEEDUP[kind], INSTANCE, "--duration", "60", latency_s=1.0)
    print(f"{kind}: exit {f.rc}, {f.summary.get('end_reason')!r}; until the landing, the estimate from the truth "
          f"and the truth from home: {f.at_land}; in all, {max(f.apart_m or [0]):.2f} m and "
          f"{f.truth_from_home_m:.2f} m; {f.summary.get('estimate', {}).get('pose_delay')}")
    # ArduCopter (its height from the barometer): the lag that lines the two tracks up, always. PX4 (its height from
    # the pose, so that its estimate is held back with it): the lag of the tracks, or the 3-D take-off rule first,
    # naming the climb's lag, the tracks', or the lift-off's (the pose rose after the estimate had); the reason
    # names a delay every time (6 runs of 6: the tracks' 0.86-0.92 s, the lift-off's 0.70-0.90 s)
    reason = f.summary["end_reason"]
    assert f.rc == 16, f.err
    said = re.search(r"^pose feed late: the pose's track lags the estimate's by ([0-9.]+) s|"
                     r"in the take-off \(the pose(?: lags the climb by|'s track lags the estimate's by| rose| had "
                     r"not risen) ([0-9.]+) s(?: after the estimate(?: had)?)?: a late feed\): landing$|"
                     r"^pose and estimate disagree: .* in the take-off: landing(?: \(the pose's "
                     r"track then found to lag the estimate's by ([0-9.]+) s: a late feed\))?$", reason)
    assert said, reason
    if kind == "ardupilot":  # the tracks lined up on the climb, before any distance rule acted: the feed's 1 s
        assert said[1] is not None and 0.8 <= float(said[1]) <= 1.2, reason
    else:  # (PX4's estimate lags with the late pose: the tracks' lag 0.76-1.02 s, the climb's 1.06-1.27 s; the
        # lift-off's 0.30-0.90 s, the least the delay can be, for PX4's own rise is held back by the late pose too)
        named = next((g for g in said.groups() if g is not None), None)
        least_s = 0.25 if " rose " in reason else 0.6
        assert named is not None and least_s <= float(named) <= 1.5, reason
    # when it was sent to land, the estimate had been within 1 m of the truth (the bound); on ArduCopter,
    # which is caught on the climb, the vehicle was within 1 m of home too. (PX4, its height from the late pose,
    # wanders as it climbs: 0.2-1.2 m from home when sent to land, the most on a loaded machine)
    assert f.at_land is not None and f.at_land[0] < 1.0, f.at_land
    if kind == "ardupilot":
        assert f.at_land[1] < 1.0, f.at_land


# a bias on the simulated accelerometers once the vision is withheld (SITL's IMUs are otherwise too good to
# drift): ArduCopter's SIM_ACCn_BIAS; PX4's accelerometer calibration offset, which SIH's IMU is read through
IMU_BIAS = {"ardupilot": {f"SIM_ACC{i}_BIAS_{axis}": 0.5 for i in (1, 2, 3) for axis in "XY"},
            "px4": {f"CAL_ACC0_{axis}OFF": 0.5 for axis in "XY"}}


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_vision_withheld_from_the_autopilot_for_2_s_in_flight_is_braked_before_the_estimate_is_1_m_off(
        tmp_path, kind, need_sitl, udp_port):
    # apf-gcs still has the pose, but the relay loses every vision message toward the autopilot for 2 s of its
    # time, mid-circle, and its IMU takes a bias then: its estimate coasts away on it. apf-gcs compares the two
    # every period and brakes while they disagree
    need_sitl(kind)
    losses = VisionWithheld(hold_ms=2000)
    losses.on = False
    f = fly_indoors(kind, tmp_path, udp_port, SPEEDUP[kind], INSTANCE, "--duration", "40", losses=losses,
                    losses_after_rows=300, params_with_losses=IMU_BIAS[kind])
    agreement = f.summary.get("estimate", {}).get("pose_agreement", {})
    brake_ms = agreement.get("first_brake_ms")
    apart = np.asarray(f.apart_m)
    at_ms = np.asarray(f.apart_at_ms)
    before = apart[at_ms <= brake_ms] if brake_ms is not None else apart
    print(f"{kind}: exit {f.rc}, {f.summary.get('end_reason')!r}; lost {losses.lost} from {losses.first_ms} to "
          f"{losses.last_ms} ms; the estimate from the truth: max {apart.max():.2f} m, before the brake at "
          f"{brake_ms} ms {before.max():.2f} m; {agreement}")
    # (the relay reads the vehicle's clock from what it sends: on a loaded machine in steps of up to 0.2 s, so
    # the last message lost can be 1.88 s after the first: a fresh clone's quiet suite)
    assert losses.lost > 20 and losses.last_ms - losses.first_ms >= 1800, (losses.lost, losses.first_ms,
                                                                            losses.last_ms)
    # braked before the estimate was 1 m off: it drifted past the agreement's 0.5 m (to 1.5-2.9 m, and once on
    # PX4 to 0.70 m only, not 0.5 s long enough to brake on), and whatever of it came before a brake was under 1 m
    assert apart.max() > 0.5, "the estimate never drifted: nothing was tested"
    assert before.max() < 1.0 and (brake_ms is not None or apart.max() < 1.0), (brake_ms, before.max())
    assert f.rc == 0 and f.summary["end_reason"] == "mission complete", f.err


# the second stand-in (its own process and link, Motive's y-up axes), at a hard corner of the feed matrix that
# each autopilot holds (benchmarks/studies/indoor_matrix.py): ArduCopter, a late, slow, noisy feed in bursts with
# no attitude (truth RMS 0.023-0.038 m over those corners); PX4 SIH, whose estimate is itself 0.07-0.17 m from
# its truth and which takes no bursts, a steady noisy one (0.12-0.14 m)
STANDIN_CORNER = {"ardupilot": ("--latency", "0.05", "--rate", "20", "--noise", "0.01", "--burst", "3",
                                "--no-attitude"),
                  "px4": ("--latency", "0.01", "--rate", "120", "--noise", "0.01", "--no-attitude")}
TRUTH_RMS_M = {"ardupilot": 0.15, "px4": 0.25}


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_second_positioning_system_in_y_up_axes_flies_the_circle_measured_on_the_truth(tmp_path, kind,
                                                                                          need_sitl, udp_port):
    need_sitl(kind)
    f = fly_on_standin(kind, tmp_path, udp_port, SPEEDUP[kind], INSTANCE, "--duration", "45",
                       standin=STANDIN_CORNER[kind])
    print(f"{kind}: exit {f.rc}; truth RMS {f.truth_rms_m}; apf-gcs RMS {f.summary.get('rms_error_m')}; "
          f"estimate from the truth median {np.median(f.apart_m) if f.apart_m else None}")
    assert f.rc == 0 and f.summary["end_reason"] == "mission complete", f.err
    assert f.summary["pose_stats"]["accepted"] > 100 and f.standin_rc == 0
    assert f.truth_rms_m is not None and f.truth_rms_m <= TRUTH_RMS_M[kind], f.truth_rms_m
    assert len(f.apart_m) > 100 and np.median(f.apart_m) < 0.2, np.median(f.apart_m)
