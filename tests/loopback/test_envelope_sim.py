"""The safety envelope against apf-sim as its own process: the wind that the
paper's law cannot beat, the battery, and apf-sim's own RTL. After apf-gcs
has ended, the vehicle is watched a while longer: what it was left doing is
the test, not only what apf-gcs said."""

import math

import pytest

from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.procs import MISSION_DIR, finish, free_udp_port, gcs, soundly

SPEEDUP = "20"
ARDUCOPTER_BRAKE = 17


def watch_after(sim, vehicle_s: float) -> tuple[float, dict]:
    """The vehicle's largest horizontal distance from its take-off point (0, 0) over the next
    ``vehicle_s`` seconds of its clock, and its newest HEARTBEAT and EXTENDED_SYS_STATE."""
    first = sim.position()
    farthest = math.hypot(first.x, first.y)
    while True:
        p = sim.recv("LOCAL_POSITION_NED", timeout_s=5.0)
        farthest = max(farthest, math.hypot(p.x, p.y))
        if (p.time_boot_ms - first.time_boot_ms) / 1000.0 >= vehicle_s:
            break
    return farthest, {"mode": sim.latest("HEARTBEAT").custom_mode, "armed": bool(
        sim.latest("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)}


def fly_against(apf_sim, tmp_path, sim_params: tuple[str, ...], *flags: str):
    """apf-sim with these parameters (its own process, watched by the fixture's client); apf-gcs
    connected to it through apf-sim's --out, flying the rectangle with these flags (paced by the wall: flown
    again at half the speed-up if its schedule slipped, ``soundly``)."""
    sims = []

    def fly(speedup: int):
        port = free_udp_port()
        params = [a for p in sim_params for a in ("--param", p)]
        sims.append(apf_sim("--speedup", str(speedup), "--out", f"udpout:127.0.0.1:{port}", *params))
        flight = gcs("--connect", f"udpin:127.0.0.1:{port}", "--set-failsafe-params",
                     "--mission", "rectangle", "--speedup", str(speedup), *flags,
                     log_dir=tmp_path)
        return finish(flight, timeout_s=180)

    rc, summary, err = soundly(fly, int(SPEEDUP))
    return sims[-1], rc, summary, err


# the case: the paper's law in the AR Drone mapping against a 2 m/s wind it cannot beat
# (docs/laws.md), a 20 m fence. Once with the watchdog (it ends the track first, a few metres out), once
# without it (--max-error 0): the vehicle's fence ends it at the wall.
@pytest.mark.parametrize(("flags", "rc_wanted", "reason"), [
    ((), 8, "diverging: "), (("--max-error", "0"), 7, "fence breach")], ids=["watchdog", "fence"])
def test_the_paper_law_in_wind_it_cannot_beat_ends_inside_the_fence(apf_sim, tmp_path, flags, rc_wanted, reason):
    sim, rc, summary, err = fly_against(
        apf_sim, tmp_path, ("SIM_WIND_SPD=2", "SIM_WIND_DIR=250"),
        "--law", "paper", "--output", "attitude", "--airframe", "ardrone", "--fence-radius", "20", *flags)
    assert rc == rc_wanted, err
    assert summary["end_reason"].startswith(reason) and summary["error"] == summary["end_reason"]
    assert summary["farthest_from_home_m"] < 22.0
    farthest, hb = watch_after(sim, vehicle_s=60.0)  # a minute in the wind, left to the autopilot's BRAKE
    assert hb == {"mode": ARDUCOPTER_BRAKE, "armed": True}
    assert farthest < 22.0


def test_the_same_wind_with_the_preview_law_is_no_alarm(apf_sim, tmp_path):
    # what beats the wind (docs/laws.md) trips nothing: the watchdog and the fence stay quiet
    sim, rc, summary, err = fly_against(apf_sim, tmp_path, ("SIM_WIND_SPD=2", "SIM_WIND_DIR=250"),
                                        "--law", "preview", "--output", "attitude", "--airframe", "ardrone",
                                        "--fence-radius", "20", "--duration", "60")
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert not [k for k in summary["flight_stats"] if k.startswith(("fence_breach", "diverged", "battery"))]


@pytest.mark.parametrize("fence_action", ["land", "rtl"])
def test_a_fence_action_leaves_the_vehicle_in_that_mode_and_on_the_ground(apf_sim, tmp_path, fence_action):
    sim, rc, summary, err = fly_against(
        apf_sim, tmp_path, ("SIM_WIND_SPD=2", "SIM_WIND_DIR=250"),
        "--law", "paper", "--output", "attitude", "--airframe", "ardrone", "--fence-radius", "20",
        "--fence-action", fence_action)
    assert rc == 8 and summary["final_mode"] == fence_action.upper(), err
    # apf-gcs ends once the mode is shown; the autopilot then brings it down (RTL: home first)
    sim.wait("HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, timeout_s=60)  # or raises
    p = sim.position()
    assert -p.z < 0.1 and (math.hypot(p.x, p.y) < 1.0 if fence_action == "rtl" else math.hypot(p.x, p.y) < 22.0)


def test_a_draining_battery_lands_it_with_exit_9(apf_sim, tmp_path):
    # SIM_BATT_DRAIN_S: a full charge lasts this many vehicle seconds; 15 % (--battery-land) is left after
    # 85 s of it. The warning (30 %) comes first, once.
    sim, rc, summary, err = fly_against(apf_sim, tmp_path, ("SIM_BATT_DRAIN_S=150",))
    assert rc == 9, err
    assert summary["end_reason"].startswith("battery low: ") and summary["final_mode"] == "LAND"
    assert err.count("warning: battery at") == 1
    sim.wait("HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, timeout_s=60)  # landed
    assert -sim.position().z < 0.1


def test_end_rtl_leaves_the_vehicle_returning_in_rtl_and_the_mission_a_success(tmp_path):
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "max", "--duration",
                                  "20", "--end", "rtl", log_dir=tmp_path))
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert summary["final_mode"] == "RTL"  # the autopilot's own return, flying home: apf-gcs commands no more
