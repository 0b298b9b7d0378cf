"""ArduCopter SITL's own ship (``SIM_SHIP_*``) as the judge of a landing on it.

The ship simulator carries a vehicle that is landed within ``SIM_SHIP_DSIZE``
of the ship's centre, and leaves one that landed off the deck where it touched
down. So a landing was on the deck if, once disarmed, the vehicle's truth
(SIM_STATE) keeps within the deck's radius of the ship and moves at the ship's
speed. The ship's position is its beacon (system 17's GLOBAL_POSITION_INT,
5 Hz) carried forward by its own velocity to the moment of the truth sample.
"""

from __future__ import annotations

import bisect
import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from apf_gcs.core.frames import geodetic_to_ned

from .procs import finish, gcs, tlog_messages
from .sitl import Observer, start

SHIP_SYSID = 17
SHIP_PARAMS = {"SIM_SHIP_ENABLE": 1, "SIM_SHIP_SPEED": 0, "SIM_SHIP_PSIZE": 40}  # still until set in flight


@dataclass
class Ride:
    """The disarmed vehicle against the ship, over a watch."""

    samples: int
    max_offset_m: float  # the largest horizontal distance from the ship's centre
    median_offset_m: float  # its median: where on the deck the vehicle sits (carried rigidly: where it touched)
    ship_speed_m_s: float  # the mean of the ship's beacon speed
    vehicle_speed_m_s: float  # the mean of the truth's horizontal speed
    armed: bool  # was the vehicle armed at any time of it
    touchdown_truth_m: float = math.nan  # the simulator's truth (dataflash SIM) against the beacon, at touchdown

    def on_deck(self, deck_radius_m: float) -> bool:
        return (self.samples > 0 and not self.armed and self.max_offset_m <= deck_radius_m
                and abs(self.vehicle_speed_m_s - self.ship_speed_m_s) <= 0.25 * max(1.0, self.ship_speed_m_s))


class ShipJudge:
    def __init__(self, obs: Observer, speedup: float) -> None:
        if SHIP_SYSID not in obs.others:
            raise ValueError(f"the observer must also read system {SHIP_SYSID} (Observer(..., also=(17,)))")
        self.obs, self.speedup = obs, speedup
        obs.request("SIM_STATE", 20)
        obs.wait(lambda o: "SIM_STATE" in o.last and "GLOBAL_POSITION_INT" in o.others[SHIP_SYSID], 60,
                 "the vehicle's truth (SIM_STATE) and the ship's beacon")

    def offset_m(self) -> tuple[float, float, float]:
        """(the truth's horizontal distance from the ship's centre, the ship's speed, the truth's speed)."""
        o = self.obs
        truth, ship = o.last["SIM_STATE"], o.others[SHIP_SYSID]["GLOBAL_POSITION_INT"]
        lat, lon = ((truth.lat_int / 1e7, truth.lon_int / 1e7) if getattr(truth, "lat_int", 0)
                    else (truth.lat, truth.lon))
        age_s = (o.rx_s[(o.sysid, "SIM_STATE")] - o.rx_s[(SHIP_SYSID, "GLOBAL_POSITION_INT")]) * self.speedup
        vn, ve = ship.vx / 100.0, ship.vy / 100.0
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, ship.lat / 1e7, ship.lon / 1e7, 0.0)
        return (math.hypot(n - vn * age_s, e - ve * age_s), math.hypot(vn, ve), math.hypot(truth.vn, truth.ve))

    def set_speed(self, speed_m_s: float) -> None:
        self.obs.set_param("SIM_SHIP_SPEED", speed_m_s)

    def ride(self, vehicle_s: float) -> Ride:
        """Watch the vehicle against the ship for this long of vehicle time (the vehicle's HEARTBEATs)."""
        o = self.obs
        beats, last = 0, o.last["HEARTBEAT"]
        offsets, ships, speeds, armed = [], [], [], False
        deadline = time.monotonic() + vehicle_s / self.speedup * 10 + 30
        last_truth = None
        while beats < vehicle_s and time.monotonic() < deadline:
            if o.last["HEARTBEAT"] is not last:
                last, beats = o.last["HEARTBEAT"], beats + 1
                armed |= o.armed
            if o.last["SIM_STATE"] is not last_truth:
                last_truth = o.last["SIM_STATE"]
                d, s, v = self.offset_m()
                offsets.append(d)
                ships.append(s)
                speeds.append(v)
            time.sleep(0.01)
        n = len(offsets)
        return Ride(n, max(offsets, default=math.inf), statistics.median(offsets) if offsets else math.inf,
                    sum(ships) / max(1, n), sum(speeds) / max(1, n), armed)


def land_on_ship(log_dir: Path, speed_m_s: float, deck_m: float, speedup: float, *flags: str,
                 duration_s: float = 30.0, below: tuple[float, dict[str, float]] | None = None):
    """One cold boot of ArduCopter SITL instance 0 with its ship, still until the vehicle is airborne
    (then ``speed_m_s``), and one apf-gcs flight that follows the ship's beacon for ``duration_s`` and
    lands on it. ``below``: (a height, parameters) set once the vehicle is below that height above home
    (a ship that speeds up in the descent: SIM_SHIP_SPEED; a beacon that stops: SIM_SHIP_ENABLE 0).
    Returns (exit code, summary, stderr, the ride after it, or None when it did not land)."""
    params = {**SHIP_PARAMS, "SIM_SHIP_DSIZE": deck_m}
    with start("ardupilot", int(speedup), 0, observer=True, params=params) as sitl:
        obs = Observer(sitl.observer_url, also=(SHIP_SYSID,))
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            judge = ShipJudge(obs, speedup)
            obs.request("GLOBAL_POSITION_INT", 20)  # the height that ``below`` waits for, at the truth's rate
            flight = gcs("--connect", sitl.connect, *sitl.failsafe_flags,
                         "--target", f"mavlink:{SHIP_SYSID}", "--end", "land-on-target",
                         "--pad-radius", str(deck_m), "--duration", str(duration_s), "--speedup", str(speedup),
                         *flags, log_dir=log_dir)
            obs.wait(lambda o: flight.poll() is not None or (
                o.armed and o.last.get("GLOBAL_POSITION_INT") is not None
                and o.last["GLOBAL_POSITION_INT"].relative_alt > 1000), 300, "the vehicle airborne")
            judge.set_speed(speed_m_s)
            if below is not None:  # once the vehicle is down to this height (the descent): these parameters
                height_m, params = below
                obs.wait(lambda o: flight.poll() is not None
                         or o.last["GLOBAL_POSITION_INT"].relative_alt < height_m * 1000.0,
                         600, f"the vehicle below {height_m:g} m")
                for name, value in params.items():
                    obs.set_param(name, value)
            rc, summary, err = finish(flight, timeout_s=600)
            ride = judge.ride(10) if rc == 0 else None
        finally:
            obs.close()
        sitl.stop()  # its dataflash log complete
        td = (summary.get("landing") or {}).get("touchdown")
        if ride is not None and td is not None and (bin_path := sitl.dataflash()) is not None:
            ride.touchdown_truth_m = touchdown_truth_m(bin_path, log_dir / "flight.tlog", td["t_s"])
    return rc, summary, err, ride


def touchdown_truth_m(bin_path: Path, tlog: Path, t_s: float) -> float:
    """The vehicle's horizontal distance from the ship's centre at vehicle time ``t_s``, in truth: the dataflash
    log's SIM (the simulator's position, TimeUS on the vehicle's clock) against the ship's beacon (its
    time_boot_ms on the same clock), both interpolated to ``t_s``."""
    from apf_gcs.mavlink.dialect import dataflash

    sim: list[tuple[float, float, float]] = []
    log = dataflash(str(bin_path))
    while (m := log.recv_match(type=["SIM"])) is not None:
        sim.append((m.TimeUS / 1e6, m.Lat, m.Lng))
    ship = sorted((m.time_boot_ms / 1000.0, m.lat / 1e7, m.lon / 1e7) for m in tlog_messages(tlog)
                  if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == SHIP_SYSID)
    a, b = _at(sim, t_s), _at(ship, t_s)
    if a is None or b is None:
        return math.nan
    n, e, _ = geodetic_to_ned(a[0], a[1], 0.0, b[0], b[1], 0.0)
    return math.hypot(n, e)


def _at(rows: list[tuple[float, float, float]], t_s: float) -> tuple[float, float] | None:
    """(lat, lon) linearly interpolated to ``t_s`` from time-sorted rows, or None outside them."""
    times = [r[0] for r in rows]
    if len(rows) < 2 or not times[0] <= t_s <= times[-1]:
        return None
    i = min(max(bisect.bisect_right(times, t_s) - 1, 0), len(rows) - 2)
    (t0, la0, lo0), (t1, la1, lo1) = rows[i], rows[i + 1]
    a = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
    return la0 + a * (la1 - la0), lo0 + a * (lo1 - lo0)


def beacon_tracking(tlog: Path, from_s: float, to_s: float, vehicle_sysid: int = 1) -> tuple[float, float, int]:
    """The horizontal error of the vehicle's LOCAL_POSITION_NED to the ship's beacon interpolated to the same
    time_boot_ms (one clock: SITL's) and put in the local frame about the vehicle's HOME_POSITION, over
    [from_s, to_s] of vehicle time: (RMS, max, n). What apf-gcs saw, judged against what the ship sent."""
    ship: list[tuple[float, float, float]] = []
    vehicle: list[tuple[float, float, float]] = []
    home = None
    for m in tlog_messages(tlog):
        kind, src = m.get_type(), m.get_srcSystem()
        if kind == "GLOBAL_POSITION_INT" and src == SHIP_SYSID:
            ship.append((m.time_boot_ms / 1000.0, m.lat / 1e7, m.lon / 1e7))
        elif kind == "LOCAL_POSITION_NED" and src == vehicle_sysid:
            vehicle.append((m.time_boot_ms / 1000.0, m.x, m.y))
        elif kind == "HOME_POSITION" and src == vehicle_sysid:
            home = (m.latitude / 1e7, m.longitude / 1e7)
    if len(ship) < 2 or home is None:
        return math.nan, math.nan, 0
    ship.sort()
    times = [r[0] for r in ship]
    errs = []
    for t, n_m, e_m in vehicle:
        if not (from_s <= t <= to_s) or not times[0] <= t <= times[-1]:
            continue
        i = min(max(bisect.bisect_right(times, t) - 1, 0), len(ship) - 2)
        (t0, la0, lo0), (t1, la1, lo1) = ship[i], ship[i + 1]
        a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
        sn, se, _ = geodetic_to_ned(la0 + a * (la1 - la0), lo0 + a * (lo1 - lo0), 0.0, home[0], home[1], 0.0)
        errs.append(math.hypot(n_m - sn, e_m - se))
    if not errs:
        return math.nan, math.nan, 0
    return math.sqrt(sum(x * x for x in errs) / len(errs)), max(errs), len(errs)
