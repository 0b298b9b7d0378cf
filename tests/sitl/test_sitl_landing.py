"""Landing on the moving target against the real autopilots, from a cold boot.

ArduCopter with ArduPilot's own ship: the ship is still until the vehicle is
airborne (SIM_SHIP_SPEED 0, then set by PARAM_SET), then sails its 40 m circle;
apf-gcs follows its beacon (system 17), lands on it and disarms. ArduPilot's
simulator judges: a vehicle landed within the deck's radius rides the ship,
one that missed stays behind. Instance 0 only: the ship's beacon is fixed to
its SERIAL1."""

import pytest

from apf_gcs.testing.ship import land_on_ship

pytestmark = [pytest.mark.sitl, pytest.mark.integration]
SPEEDUP = 10


@pytest.mark.parametrize(("speed", "deck"), [(1.0, 0.75), (3.0, 0.5)], ids=["1 m/s, deck 0.75 m", "3 m/s, deck 0.5 m"])
def test_arducopter_lands_on_its_moving_ship_and_rides_the_deck(tmp_path, speed, deck, need_sitl):
    need_sitl("ardupilot")
    rc, summary, err, ride = land_on_ship(tmp_path, speed, deck, SPEEDUP)
    assert rc == 0, err
    landing = summary["landing"]
    assert summary["end_reason"] == "landed on the target" and landing["result"] == "landed", landing
    assert landing["disarmed"] and summary["final_armed"] is False
    assert landing["touchdown"]["error_m"] < deck / 2, landing
    assert ride is not None and ride.on_deck(deck), ride  # ArduPilot's verdict: it rides the ship
