"""Landing on the moving target against the real autopilots, from a cold boot.

ArduCopter with ArduPilot's own ship: the ship is still until the vehicle is
airborne (SIM_SHIP_SPEED 0, then set by PARAM_SET), then sails its 40 m circle;
apf-gcs follows its beacon (system 17), lands on it and disarms. ArduPilot's
simulator judges: a vehicle landed within the deck's radius rides the ship,
one that missed stays behind. Instance 0 only: the ship's beacon is fixed to
its SERIAL1."""

import subprocess
import sys

import pytest

from apf_gcs.testing.procs import MISSION_DIR, ROOT, finish, gcs
from apf_gcs.testing.ship import land_on_ship
from apf_gcs.testing.sitl import flown

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
SPEEDUP = 5  # (at 10, a fresh clone's suite once lost the ship's beacon for over a wall second: pad lost)


@pytest.mark.parametrize(("speed", "deck"), [(1.0, 0.75), (3.0, 0.5)], ids=["1 m/s, deck 0.75 m", "3 m/s, deck 0.5 m"])
def test_arducopter_lands_on_its_moving_ship_and_rides_the_deck(tmp_path, speed, deck, need_sitl):
    need_sitl("ardupilot")
    rc, summary, err, ride = land_on_ship(tmp_path, speed, deck, SPEEDUP)
    assert rc == 0, err
    landing = summary["landing"]
    assert summary["end_reason"] == "landed on the target" and landing["result"] == "landed", landing
    assert landing["disarmed"] and summary["final_armed"] is False
    assert ride is not None and ride.on_deck(deck), ride  # ArduPilot's verdict: it rides the ship
    assert ride.touchdown_truth_m < deck / 2, ride  # the simulator's own position at touchdown (dataflash SIM)
    # apf-gcs's own figure is its estimate against the beacon's, each a GPS's and the beacon a link's delay old:
    # 0.09-0.19 m where the truth was 0.10-0.16 (3 m/s), and 0.26-0.28 on two loaded CI runs. It is the
    # truth's to judge the deck; the report may not tell of another landing than the one flown
    assert abs(landing["touchdown"]["error_m"] - ride.touchdown_truth_m) < deck / 2, (landing, ride)


# PX4 SIH has no deck: its pad is virtual, a mission's (missions/pad.yaml: a robot's pad driving a 6 m
# circle at 1 m/s at ground level) or the same pad streamed as an LPS feed by examples/lps_sender.py. It
# touches down on the ground where the pad is, and is disarmed. The touchdown error is in PX4's estimate,
# as the descent stopped (a static ground then drags the vehicle: the pad drives on).
# PX4 SIH runs at 5 times real time here: at 10 on two loaded cores its own loops starve and the vehicle
# swings about the pad by 0.5 m/s (it landed 5 of 6 there, 6 of 6 at 5; benchmarks/studies/ship_landing.py
# --px4 measures the rate). It flies twice at most from a cold boot, one must land, and a flight that does
# not land must say so honestly: exit 10, a landing aborted, the vehicle held or down.
PX4_SPEEDUP = 5


def fly_px4_pad(tmp_path, source: str, udp_port: int):
    target = ("--mission", str(MISSION_DIR / "pad.yaml")) if source == "mission" else (
        "--target", f"lps:127.0.0.1:{udp_port}", "--duration", "30")
    sender = None
    if source == "lps":  # the pad's point in the sender's clock from now on, 30 samples/s of it
        sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"),
                                   "--port", str(udp_port), "--mission", str(MISSION_DIR / "pad.yaml"),
                                   "--speedup", str(PX4_SPEEDUP), "--rate", "30", "--duration", "2000"])
    try:
        return flown("px4", PX4_SPEEDUP, 2, lambda sitl: finish(gcs(
            "--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), *target, "--end",
            "land-on-target",
            "--speedup", str(PX4_SPEEDUP), log_dir=tmp_path), timeout_s=300))
    finally:
        if sender is not None:
            sender.kill()
            sender.wait()


@pytest.mark.parametrize("source", ["mission", "lps"])
def test_px4_lands_on_a_virtual_pad_moving_at_1_m_s_and_is_disarmed(tmp_path, source, need_sitl, udp_port):
    need_sitl("px4")
    for attempt in (1, 2):
        rc, summary, err = fly_px4_pad(tmp_path / f"flight-{attempt}", source, udp_port)
        landing = summary.get("landing") or {}
        if rc == 0:
            break
        # not landed: honestly so, or the test fails here
        assert rc == 10 and summary["end_reason"].startswith("landing aborted: "), err
        if landing.get("disarmed"):  # down off the pad: disarmed by apf-gcs
            assert summary["final_armed"] is False and landing["result"] != "landed", landing
        else:  # out of attempts: holding in the air
            assert summary["final_armed"] is True and "LOITER" in summary["final_mode"], summary["final_mode"]
        print(f"PX4 SIH flight {attempt} did not land ({summary['end_reason']}): exit 10, as it must")
    assert rc == 0, err
    assert summary["end_reason"] == "landed on the target" and landing["result"] == "landed", landing
    assert landing["disarmed"] and summary["final_armed"] is False
    assert landing["touchdown"]["error_m"] <= 0.25, landing  # the goal is 0.15 m: benchmarks/studies/
    assert -0.6 <= landing["touchdown"]["vertical_speed_m_s"] < 0.0, landing


def test_arducopter_whose_ship_stops_reporting_in_the_descent_climbs_back_and_holds(tmp_path, need_sitl):
    # SIM_SHIP_ENABLE 0 once the vehicle is below 1 m: the ship's beacon stops. No pad, no landing: it climbs
    # back to the approach height where it was, and holds there in BRAKE (exit 10, the landing's reason)
    need_sitl("ardupilot")
    rc, summary, err, _ = land_on_ship(tmp_path, 1.0, 0.75, SPEEDUP, below=(1.0, {"SIM_SHIP_ENABLE": 0.0}))
    assert rc == 10, err
    assert summary["end_reason"] == "landing aborted: the pad stopped reporting", summary["end_reason"]
    landing = summary["landing"]
    assert landing["touchdown"] is None and landing["aborts"][-1]["why"] == "the pad stopped reporting"
    assert (summary["final_mode"], summary["final_armed"]) == ("BRAKE", True)


def test_arducopter_whose_ship_speeds_up_under_the_committed_vehicle_never_touches_down_off_the_deck(
        tmp_path, need_sitl):
    # SIM_SHIP_SPEED 5 once the vehicle is below the commit height (0.3 m): the ship accelerates from 1 to
    # 5 m/s at 3 m/s^2. The vehicle aborts and climbs (then holds: a 5 m/s ship turns too hard on its circle
    # to begin another descent), or it was on the deck already and rides it; it never touches down off it
    need_sitl("ardupilot")
    rc, summary, err, ride = land_on_ship(tmp_path, 1.0, 0.75, SPEEDUP, below=(0.3, {"SIM_SHIP_SPEED": 5.0}))
    landing = summary["landing"]
    if rc == 0:  # down before the ship sped up: ArduPilot's verdict, it rides the deck
        assert ride is not None and ride.on_deck(0.75), ride
        return
    assert rc == 10 and summary["end_reason"].startswith("landing aborted: "), err
    assert landing["touchdown"] is None, landing  # no touchdown at all, on the deck or off it
    # the first abort names the acceleration, or the speed it left the vehicle behind at
    assert any(w in landing["aborts"][0]["why"] for w in ("the pad accelerates at", "too fast for the pad")), landing
    assert (summary["final_mode"], summary["final_armed"]) == ("BRAKE", True)
