"""Flying without GPS, against the real autopilots, from a cold boot: the
simulator's GPS is off and the estimator is set up for external navigation by
the parameter files that docs/indoors.md gives (docs/params/). A motion-capture
stand-in (apf_gcs.testing.mocap) streams the simulator's own truth as the pose
feed: 30 Hz, 5 mm of noise, 20 ms late. apf-gcs forwards it to the autopilot
(``--vehicle-pose``), waits for the EKF to take it, arms and tracks; the
vehicle is measured against the truth, not only against its estimate."""

import math
import time
from dataclasses import dataclass

import numpy as np
import pytest

from apf_gcs.testing.mocap import MocapStandin, indoor_params
from apf_gcs.testing.procs import MISSION_DIR, finish, gcs
from apf_gcs.testing.sitl import Observer, start

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
SPEEDUP = 5
INSTANCE = 6
ALT_OFFSET = {"ardupilot": 0.0, "px4": 2.5}
# where each simulator puts its vehicle: the estimator's origin, whose magnetic declination its compass needs
ORIGIN = {"ardupilot": "-35.363261,149.16523,584", "px4": "47.3977432,8.5455942,489.4"}


@dataclass
class Flown:
    """What a GPS-free flight left: apf-gcs's exit, summary and stderr; the estimate's distance from the
    truth in flight; and, after a pose feed that stopped, the vehicle's fate in the simulator's truth."""

    rc: int = -1
    summary: dict | None = None
    err: str = ""
    apart_m: list | None = None
    disarmed_after_s: float | None = None  # wall seconds from the feed's stop to the vehicle's disarm
    truth_up_m: float | None = None  # the truth's height when it was disarmed
    modes: list | None = None


def fly_indoors(kind, tmp_path, udp_port, *flags, mission="circle", stop_after_rows=None, **standin):
    """One GPS-free flight from a cold boot (``stop_after_rows``: the pose feed dies once the track has logged
    this many rows, and the vehicle is watched until it is disarmed)."""
    out = Flown()
    with start(kind, SPEEDUP, INSTANCE, observer=True, params=indoor_params(kind)) as sitl:
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        mocap = None
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            mocap = MocapStandin(obs, kind, udp_port, SPEEDUP, **standin)
            flight = gcs("--connect", sitl.connect, "--sysid", str(sitl.sysid), "--mission",
                         str(MISSION_DIR / f"{mission}.yaml"), "--speedup", str(SPEEDUP), "--alt-offset",
                         str(ALT_OFFSET[kind]), "--vehicle-pose", f"lps:127.0.0.1:{udp_port}",
                         f"--pose-origin={ORIGIN[kind]}", *flags, log_dir=tmp_path)
            out.apart_m, stopped_at = [], None
            deadline = time.monotonic() + 400
            while flight.poll() is None:
                assert time.monotonic() < deadline, "the flight did not end"
                lp = obs.last.get("LOCAL_POSITION_NED")
                if lp is not None and obs.armed and -lp.z > 0.5 and stopped_at is None:
                    e, n, _ = mocap.truth_enu()
                    out.apart_m.append(math.hypot(lp.y - e, lp.x - n))
                if stop_after_rows is not None and stopped_at is None and rows(tmp_path, mission) >= stop_after_rows:
                    mocap.stop()
                    stopped_at = time.monotonic()
                time.sleep(0.05)
            out.rc, out.summary, out.err = finish(flight)
            if stopped_at is not None:
                obs.wait(lambda o: not o.armed, 120, "the vehicle disarmed after its pose feed stopped")
                out.disarmed_after_s = time.monotonic() - stopped_at
                out.truth_up_m = mocap.truth_enu()[2]
                out.modes = list(obs.modes)
        finally:
            if mocap is not None:
                mocap.close()
            obs.close()
    return out


def rows(tmp_path, mission) -> int:
    path = tmp_path / f"{mission}.csv"
    return path.read_text().count("\n") - 1 if path.exists() else 0


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_vehicle_without_gps_flies_a_mission_on_the_external_pose(tmp_path, kind, need_sitl, udp_port):
    need_sitl(kind)
    f = fly_indoors(kind, tmp_path, udp_port)
    assert f.rc == 0, f.err
    assert f.summary["end_reason"] == "mission complete" and f.summary["pose_stats"]["accepted"] > 100, f.summary
    assert f.summary["flight_stats"]["pose_sent"] > 100
    assert f.summary["rms_error_m"] < 0.3, f.summary["rms_error_m"]
    # the estimate that apf-gcs flew on is where the vehicle really was
    assert f.apart_m and np.percentile(f.apart_m, 95) < 0.3, np.percentile(f.apart_m, 95)


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_pose_feed_that_stops_in_flight_lands_the_vehicle_and_says_why(tmp_path, kind, need_sitl, udp_port):
    # the positioning system dies mid-track: apf-gcs sees no sample for --pose-timeout (0.5 s) and lands the
    # vehicle where it is (exit 11), unless the autopilot's own failsafe acted first (a takeover, exit 5,
    # quoting it). Either way the vehicle comes down and is disarmed, and the truth says it is on the ground
    need_sitl(kind)
    f = fly_indoors(kind, tmp_path, udp_port, stop_after_rows=200)
    assert f.rc in (11, 5), f.err
    if f.rc == 11:
        assert f.summary["end_reason"].startswith("vehicle pose lost: no sample from --vehicle-pose"), f.summary
    assert f.truth_up_m is not None and f.truth_up_m < 0.3, (f.truth_up_m, f.modes)
    print(f"{kind}: exit {f.rc}, {f.summary['end_reason']!r}; disarmed {f.disarmed_after_s:.1f} s (wall) after "
          f"the feed stopped, the truth {f.truth_up_m:.2f} m up; modes {f.modes}")


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_check_shows_whether_the_autopilot_is_set_up_for_an_external_position(tmp_path, kind, need_sitl, udp_port):
    # with the documented parameter file: set up; with the stock parameters (a GPS vehicle): not, naming them
    need_sitl(kind)
    for params, wanted in ((indoor_params(kind), "ok"), ({}, "NOT READY")):
        with start(kind, SPEEDUP, INSTANCE, params=params) as sitl:
            rc, summary, err = finish(gcs("--connect", sitl.connect, "--sysid", str(sitl.sysid), "--check",
                                          "--vehicle-pose", f"lps:127.0.0.1:{udp_port}", log_dir=tmp_path),
                                      timeout_s=120)
        rows = {r["item"]: r for r in summary["rows"]}
        assert rows["external navigation"]["state"] == wanted, rows["external navigation"]
        if wanted != "ok":
            assert rc == 4 and "not set up for an external position: set" in rows["external navigation"]["detail"]
