"""apf-sim's ship (sim/ship.py), in-process: it sails ArduPilot SITL's ship's circle (from home heading
north, clockwise, accelerating at 3 m/s^2 at most), its beacon is system 17 component 34 at 5 Hz with its
velocity, and it carries a vehicle landed on its deck, and only one on it."""

import math

import pytest

from apf_gcs.core import frames
from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.testing.simclient import Wire
from apf_sim.ship import Ship
from apf_sim.telemetry import Home
from apf_sim.vehicle import Landed, Vehicle

DT = 0.01


def ship_with(**params) -> tuple[Ship, Vehicle]:
    v = Vehicle(dt_s=DT)
    for name, value in {"SIM_SHIP_ENABLE": 1, **params}.items():
        v.params[name].value = value
    return Ship(v, Home()), v


def sail(ship: Ship, vehicle: Vehicle, seconds: float) -> None:
    for _ in range(int(round(seconds / DT))):
        vehicle.t_s += DT
        ship.step(DT)


def test_that_the_ship_sails_a_clockwise_circle_from_home_heading_north_at_its_speed():
    ship, v = ship_with(SIM_SHIP_SPEED=2.0, SIM_SHIP_PSIZE=40.0)
    sail(ship, v, 1.0)
    assert ship.speed_m_s == pytest.approx(2.0)  # 3 m/s^2 at most: there after 2/3 s
    sail(ship, v, 20.0 * math.pi / 2.0 / 2.0 - 1.0 + 2.0 / 3.0 / 2.0)  # a quarter lap (the speed-up's lag)
    e, n, _ = ship.position_enu_m
    assert e == pytest.approx(20.0, abs=0.1) and n == pytest.approx(20.0, abs=0.1)  # the circle's east
    ve, vn, _ = ship.velocity_enu_m_s
    assert ve == pytest.approx(2.0, abs=0.02) and vn == pytest.approx(0.0, abs=0.05)  # heading east now


def test_that_the_beacon_is_system_17_component_34_at_5_hz_with_its_velocity():
    ship, v = ship_with(SIM_SHIP_SPEED=1.0, SIM_SHIP_PSIZE=40.0)

    wire = Wire()
    ship.open(wire)
    sail(ship, v, 10.0)
    pos = [m for m in wire.frames if m.get_type() == "GLOBAL_POSITION_INT"]
    beats = [m for m in wire.frames if m.get_type() == "HEARTBEAT"]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in wire.frames} == {(17, 34)}
    assert 49 <= len(pos) <= 51 and 10 <= len(beats) <= 11
    assert beats[0].type == mavlink.MAV_TYPE_SURFACE_BOAT and pos[-1].relative_alt == 0
    last = pos[-1]
    n, e, _ = frames.geodetic_to_ned(last.lat / 1e7, last.lon / 1e7, 0.0, Home().lat_deg, Home().lon_deg, 0.0)
    assert math.hypot(e - ship.e_m, n - ship.n_m) < 0.2  # where it was, within a step of sailing
    assert math.hypot(last.vx, last.vy) == pytest.approx(100.0, abs=1.0)  # cm/s


@pytest.mark.parametrize(("offset_m", "carried"), [(0.4, True), (0.9, False)])
def test_that_a_vehicle_landed_on_the_deck_rides_it_and_one_beside_it_stays(offset_m, carried):
    ship, v = ship_with(SIM_SHIP_SPEED=3.0, SIM_SHIP_PSIZE=40.0, SIM_SHIP_DSIZE=0.75)
    v.body.reset((offset_m, 0.0, 0.0), 0.3)
    v.landed = Landed.ON_GROUND
    sail(ship, v, 30.0)
    e, n, _ = v.position_enu_m
    off = math.hypot(e - ship.e_m, n - ship.n_m)
    if carried:
        assert off == pytest.approx(offset_m, abs=0.02)  # rigidly: where it touched down on the deck
        assert math.hypot(*v.velocity_enu_m_s[:2]) == pytest.approx(3.0, abs=0.01)
        assert ship.carried_s == pytest.approx(30.0, abs=0.05)
    else:
        assert (e, n) == pytest.approx((offset_m, 0.0)) and off > 10.0 and ship.carried_s == 0.0
