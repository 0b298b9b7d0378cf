"""A moving landing platform: the ship of ArduPilot SITL's ship simulator
(``SIM_SHIP_*``), so that a landing on a moving deck is tested in the loopback
tier as it is on ArduCopter SITL. What it does, as that simulator does it:

* it starts at home heading north and sails a circle of diameter
  SIM_SHIP_PSIZE clockwise (its heading turns at speed / (PSIZE / 2)), at
  SIM_SHIP_SPEED, its speed changing by at most 3 m/s^2 (a speed set in flight
  takes effect at once, the ship then accelerates);
* its beacon is system SIM_SHIP_SYSID, component 34 (MAV_COMP_ID_USER10):
  HEARTBEAT (MAV_TYPE_SURFACE_BOAT) at 1 Hz, GLOBAL_POSITION_INT at 5 Hz at
  home altitude (relative_alt 0) with vx, vy and its heading, on the
  simulator's own link and clock;
* a vehicle on the ground within SIM_SHIP_DSIZE of the ship's centre moves
  with it, its yaw turning with the ship's; one that landed off the deck
  stays where it is.

ENU metres and m/s inside, MAVLink's units on the wire.
"""

from __future__ import annotations

import math
from typing import Any

from apf_gcs.core import frames
from apf_gcs.mavlink.dialect import mavlink

from .vehicle import Landed

MAX_ACCEL_M_S2 = 3.0
BEACON_COMPID = mavlink.MAV_COMP_ID_USER10
POSITION_PERIOD_S, HEARTBEAT_PERIOD_S = 0.2, 1.0


class Ship:
    def __init__(self, vehicle, home) -> None:
        self.vehicle, self.home = vehicle, home
        self.e_m = self.n_m = 0.0
        self.heading_rad = 0.0  # from north, clockwise
        self.speed_m_s = 0.0
        self.yaw_rate_rad_s = 0.0
        self.mav: Any = None  # the beacon's encoder, on the bridge's connection (open)
        self._next_position_s = self._next_heartbeat_s = 0.0
        self.carried_s = 0.0  # how long a vehicle has ridden the deck

    def p(self, name: str) -> float:
        return self.vehicle.p(name)

    @property
    def enabled(self) -> bool:
        return self.p("SIM_SHIP_ENABLE") >= 0.5

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        return (self.e_m, self.n_m, 0.0)

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        h = self.heading_rad  # NED: from north, clockwise
        return frames.ned_to_enu((self.speed_m_s * math.cos(h), self.speed_m_s * math.sin(h), 0.0))

    def open(self, conn, signing=None) -> None:
        """Send the beacon on this connection (the vehicle's), as its own system."""
        self.mav = mavlink.MAVLink(conn, srcSystem=int(self.p("SIM_SHIP_SYSID")), srcComponent=BEACON_COMPID)
        if signing is not None:
            self.mav.signing = signing  # signed as the vehicle's own frames are, or a signed link drops them

    def step(self, dt_s: float) -> None:
        """Sail one step; carry a vehicle on the deck; send what is due of the beacon."""
        if not self.enabled:
            return
        wanted = self.p("SIM_SHIP_SPEED")
        dv = MAX_ACCEL_M_S2 * dt_s
        self.speed_m_s = max(self.speed_m_s - dv, min(self.speed_m_s + dv, wanted))
        dist = self.speed_m_s * dt_s
        self.yaw_rate_rad_s = self.speed_m_s / (0.5 * self.p("SIM_SHIP_PSIZE"))
        was = (self.e_m, self.n_m)
        self.heading_rad = (self.heading_rad + self.yaw_rate_rad_s * dt_s) % (2.0 * math.pi)
        de, dn, _ = frames.ned_to_enu((dist * math.cos(self.heading_rad), dist * math.sin(self.heading_rad), 0.0))
        self.e_m, self.n_m = self.e_m + de, self.n_m + dn
        self._carry(dt_s, was)
        self._beacon()

    def on_deck(self, position_enu_m) -> bool:
        return math.hypot(position_enu_m[0] - self.e_m, position_enu_m[1] - self.n_m) <= self.p("SIM_SHIP_DSIZE")

    def _carry(self, dt_s: float, was: tuple[float, float]) -> None:
        """A vehicle on the deck (judged where the ship was) moves with it: the deck's point under it
        turns with the ship about the ship's centre and moves with it."""
        v = self.vehicle
        e, n, _ = v.position_enu_m
        on = math.hypot(e - was[0], n - was[1]) <= self.p("SIM_SHIP_DSIZE")
        if v.landed != Landed.ON_GROUND or not on:
            v.carried_velocity_enu_m_s = None
            return
        d = frames.yaw_rate_ned_to_enu(self.yaw_rate_rad_s) * dt_s  # the deck turns clockwise: negative in ENU
        re, rn = e - was[0], n - was[1]
        re, rn = re * math.cos(d) - rn * math.sin(d), re * math.sin(d) + rn * math.cos(d)
        v.body.reset((self.e_m + re, self.n_m + rn, 0.0), v.yaw_enu_rad + d)
        v.carried_velocity_enu_m_s = self.velocity_enu_m_s
        self.carried_s += dt_s

    def _beacon(self) -> None:
        if self.mav is None:
            return
        t = self.vehicle.t_s
        if t + 1e-9 >= self._next_heartbeat_s:
            self._next_heartbeat_s = t + HEARTBEAT_PERIOD_S
            self.mav.heartbeat_send(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if t + 1e-9 >= self._next_position_s:
            self._next_position_s = t + POSITION_PERIOD_S
            h = self.home
            lat, lon, alt = frames.ned_to_geodetic(frames.enu_to_ned(self.position_enu_m), h.lat_deg, h.lon_deg,
                                                   h.alt_m)
            vn, ve, _ = frames.enu_to_ned(self.velocity_enu_m_s)  # GLOBAL_POSITION_INT's vx north, vy east
            self.mav.global_position_int_send(int(round(t * 1000.0)) & 0xFFFFFFFF, int(round(lat * 1e7)),
                                              int(round(lon * 1e7)), int(round(alt * 1000)), 0,
                                              int(round(vn * 100)), int(round(ve * 100)), 0,
                                              int(round(math.degrees(self.heading_rad) * 100)) % 36000)

    def report(self) -> dict:
        """For apf-sim's stats line: where the ship is, and the vehicle against its deck."""
        e, n, _ = self.vehicle.position_enu_m
        return {"position_enu_m": [round(self.e_m, 3), round(self.n_m, 3)], "speed_m_s": round(self.speed_m_s, 3),
                "vehicle_offset_m": round(math.hypot(e - self.e_m, n - self.n_m), 4),
                "carried_s": round(self.carried_s, 3)}
