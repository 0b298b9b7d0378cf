"""A second positioning-system stand-in, written from docs/indoors.md alone: its own process, its own MAVLink
connection to the simulator's truth, its own frame conversion. Where ``mocap.MocapStandin`` is a thread of the
test that sends ENU and a yaw, this one is what an OptiTrack bridge would be: it sends in Motive's default
axes (``--pose-frame yup``: x east, y up, z south) with the rigid body's attitude as a quaternion, or with no
attitude at all, and it can hold samples back and send them in bursts, as a Wi-Fi link does.

    python -m apf_gcs.testing.lps_standin --truth tcp:127.0.0.1:5762 --kind ardupilot --to 127.0.0.1:5005 \\
        --speedup 5 --rate 30 --latency 0.02 --noise 0.005 --burst 3 --log truth.jsonl

Its connection is a ground station's: it asks the simulator for its truth (ArduPilot SITL's SIM_STATE, PX4
SIH's HIL_STATE_QUATERNION) at twice ``--rate`` (50 Hz at least) and the autopilot's estimate
(LOCAL_POSITION_NED) at 50 Hz, and with ``--log``
writes both as they come (JSON lines: ``{"truth": [e, n, u]}`` about the first truth, ``{"estimate": [e, n,
u]}``, each with its arrival's wall time), so that a study measures the flight against the truth without a
second client. Times: ``--rate`` samples per vehicle second and ``--latency`` vehicle seconds; the sender's
clock ``t`` is the wall's times ``--speedup``. It ends on SIGTERM, or after ``--duration`` wall seconds.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import random
import signal
import socket
import time

from apf_gcs.mavlink.dialect import connect, mavutil

EARTH_RADIUS_M = 6_378_137.0  # WGS-84's equatorial radius: a flat earth about the origin, metres
TRUTH = {"ardupilot": "SIM_STATE", "px4": "HIL_STATE_QUATERNION"}
TRUTH_ID = {"SIM_STATE": 108, "HIL_STATE_QUATERNION": 115, "LOCAL_POSITION_NED": 32}


def geodetic(kind: str, m) -> tuple[float, float, float, float]:
    """(lat deg, lon deg, alt m, heading rad clockwise from north) of a truth message."""
    if kind == "px4":
        w, x, y, z = m.attitude_quaternion
        return m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    if getattr(m, "lat_int", 0):
        return m.lat_int / 1e7, m.lon_int / 1e7, m.alt, m.yaw
    return m.lat, m.lon, m.alt, m.yaw


def to_yup(lat: float, lon: float, alt: float, origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """A geodetic point in Motive's axes about ``origin``: x east, y up, z south (metres)."""
    north = math.radians(lat - origin[0]) * EARTH_RADIUS_M
    east = math.radians(lon - origin[1]) * EARTH_RADIUS_M * math.cos(math.radians(origin[0]))
    return east, alt - origin[2], -north


def heading_quaternion_yup(heading_rad: float) -> tuple[float, float, float, float]:
    """The attitude (w, x, y, z) of a level body whose nose is ``heading_rad`` clockwise from north, in Motive's
    axes, where its body x axis at rest points along the system's +x (east). Its turn from east is
    counter-clockwise seen from above, pi/2 - heading, about the system's +y (up)."""
    turn = math.pi / 2 - heading_rad
    return math.cos(turn / 2), 0.0, math.sin(turn / 2), 0.0


class Standin:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = random.Random(args.seed)
        self.origin: tuple[float, float, float] | None = None
        self.pending: collections.deque[tuple[float, bytes]] = collections.deque()  # (send at wall s, line)
        self.held: list[bytes] = []  # a burst being held back
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        host, port = args.to.rsplit(":", 1)
        self.to = (host, int(port))
        self.log = open(args.log, "w") if args.log else None  # noqa: SIM115 (closed in run's finally)
        self.next_t = -math.inf
        # the truth at twice the sample rate (at least 50 Hz, of the vehicle's time): a sample is the newest truth
        # at its tick, so a truth only as fast as the samples would drop one at every jitter of the stream
        self.truth_interval_us = int(min(20_000, 1e6 / (2 * args.rate)))
        self.sent = 0
        self.stop = False

    def place(self, m) -> tuple[tuple[float, float, float], float]:
        """A truth message's position in Motive's axes about the first (the vehicle boots at its origin), and its
        heading."""
        lat, lon, alt, heading = geodetic(self.args.kind, m)
        if self.origin is None:
            self.origin = (lat, lon, alt)
        return to_yup(lat, lon, alt, self.origin), heading

    def line(self, yup: tuple[float, float, float], heading: float, t: float) -> bytes:
        x, y, z = (c + self.rng.gauss(0.0, self.args.noise) for c in yup)
        sample: dict = {"t": round(t, 4), "x": round(x, 4), "y": round(y, 4), "z": round(z, 4)}
        if self.args.attitude:
            q = heading_quaternion_yup(heading)
            sample |= {"qw": round(q[0], 6), "qx": round(q[1], 6), "qy": round(q[2], 6), "qz": round(q[3], 6)}
        return json.dumps(sample).encode()

    def write(self, record: dict) -> None:
        assert self.log is not None
        self.log.write(json.dumps(record | {"wall_s": round(time.monotonic(), 4)}) + "\n")

    def on_truth(self, m, now: float) -> None:
        a = self.args
        yup, heading = self.place(m)
        if self.log is not None:
            self.write({"truth": [round(yup[0], 4), round(-yup[2], 4), round(yup[1], 4)]})  # ENU, to measure by
        t = now * a.speedup  # the sender's clock, at the vehicle's rate
        if t < self.next_t:
            return
        self.next_t = max(self.next_t + 1.0 / a.rate, t - 1.0 / a.rate)
        self.held.append(self.line(yup, heading, t))
        if len(self.held) >= a.burst:  # a burst: held back, then sent together
            for d in self.held:
                self.pending.append((now + a.latency / a.speedup, d))
            self.held.clear()

    def send_due(self, now: float) -> None:
        while self.pending and self.pending[0][0] <= now:
            self.sock.sendto(self.pending.popleft()[1], self.to)
            self.sent += 1

    def run(self) -> None:
        a = self.args
        conn = connect(a.truth, source_system=a.source_system, retries=30)
        asked = -math.inf
        end = time.monotonic() + a.duration
        try:
            while not self.stop and time.monotonic() < end:
                now = time.monotonic()
                if now - asked > 1.0:  # a ground station's heartbeat; and ask again until it streams (a booting
                    asked = now  # autopilot may not hear the first)
                    mav = mavutil.mavlink
                    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    for name, interval_us in ((TRUTH[a.kind], self.truth_interval_us), ("LOCAL_POSITION_NED", 20_000)):
                        conn.mav.command_long_send(a.target_system, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                   0, TRUTH_ID[name], interval_us, 0, 0, 0, 0, 0)
                m = conn.recv_match(type=[TRUTH[a.kind], "LOCAL_POSITION_NED"], blocking=True, timeout=0.002)
                now = time.monotonic()
                if m is not None and m.get_srcSystem() == a.target_system:
                    if m.get_type() == TRUTH[a.kind]:
                        self.on_truth(m, now)
                    elif self.log is not None:
                        self.write({"estimate": [round(m.y, 4), round(m.x, 4), round(-m.z, 4)]})
                self.send_due(now)
        finally:
            conn.close()
            if self.log is not None:
                self.log.close()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="lps_standin", description=__doc__.split("\n\n")[0])
    p.add_argument("--truth", required=True, help="the simulator's MAVLink, a pymavlink connection string")
    p.add_argument("--kind", choices=tuple(TRUTH), required=True)
    p.add_argument("--target-system", type=int, default=1)
    p.add_argument("--source-system", type=int, default=245)
    p.add_argument("--to", required=True, help="HOST:PORT of apf-gcs's --vehicle-pose lps:")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--rate", type=float, default=30.0, help="samples per vehicle second")
    p.add_argument("--latency", type=float, default=0.02, help="vehicle seconds each sample is late")
    p.add_argument("--noise", type=float, default=0.005, help="metres, per axis")
    p.add_argument("--burst", type=int, default=1, help="samples held back and sent together")
    p.add_argument("--no-attitude", dest="attitude", action="store_false", help="no quaternion in the samples")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=3600.0, help="wall seconds")
    p.add_argument("--log", help="JSON lines of the truth and the estimate, as they come")
    args = p.parse_args(argv)
    if not (0 < args.rate < math.inf):
        p.error(f"--rate: {args.rate:g} is not a positive, finite number of samples per second")
    standin = Standin(args)

    def stop(*_) -> None:
        standin.stop = True

    signal.signal(signal.SIGTERM, stop)
    standin.run()


if __name__ == "__main__":
    main()
