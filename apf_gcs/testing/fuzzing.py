"""Hostile inputs for every path that takes them, and a harness that counts what
each path did with them. ``benchmarks/fuzz.py`` runs 100,000 per path;
``tests/test_fuzz.py`` runs a short version of the same in CI.

The paths: LPS datagrams into the feed, MAVLink datagrams into apf-gcs (its
socket reader, decoder and flight machine, mid-flight) and into apf-sim (its
reader and bridge), mission files and parameter files. For each: every input
is counted (accepted or refused), none raises, none takes long, nothing
non-finite comes out, and the memory in use stays flat.
"""

from __future__ import annotations

import gc
import math
import random
import struct
import tempfile
import time
import tracemalloc
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from apf_gcs.mavlink.dialect import mavlink as m2  # the dialect's generated module (MAVLink 2)

from .procs import MISSION_DIR
EDGE_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e999", "1e308", "-1e308", "5e-324", "1.0e-320", "0", "-0", "1_000",
                "0x10", "9" * 400, "9" * 4301, "1e", ".", "", "true", "null", "[]", "{}", "1e6", "-1e6", "1e-9"]
EDGE_FLOATS = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -0.0, 1e30, -1e30]  # float32 fields
SLOW_S = 1.0  # an input that takes longer than this is counted as a hang


@dataclass
class Report:
    path: str
    inputs: int = 0
    counted: int = 0  # inputs the path accounted for (accepted, or refused and counted)
    tracebacks: int = 0
    slow: int = 0
    non_finite_out: int = 0
    seconds: float = 0.0
    memory_growth_kb: float = 0.0  # traced memory at the end minus at a tenth of the way
    examples: list[str] = field(default_factory=list)

    def row(self) -> str:
        return (f"| {self.path} | {self.inputs} | {self.counted} | {self.tracebacks} | {self.slow} | "
                f"{self.non_finite_out} | {self.memory_growth_kb:.0f} | {self.inputs / self.seconds:,.0f} |")


def run(path: str, inputs, feed, n: int) -> Report:
    """Feed ``n`` inputs; ``feed(x)`` returns (counted, non_finite_out) for one input."""
    rep = Report(path)
    tracemalloc.start()
    t0 = time.perf_counter()
    base = None
    for k, x in enumerate(inputs):
        if k == n // 10:
            gc.collect()  # what is kept, not garbage a collection has yet to free (cycles wait for one)
            base = tracemalloc.get_traced_memory()[0]
        s = time.perf_counter()
        try:
            counted, bad_out = feed(x)
        except Exception as exc:  # noqa: BLE001 - that is what is counted here
            rep.tracebacks += 1
            if len(rep.examples) < 3:
                rep.examples.append(f"{type(exc).__name__}: {str(exc)[:120]}")
            counted, bad_out = False, False
        if time.perf_counter() - s > SLOW_S:
            rep.slow += 1
        rep.inputs += 1
        rep.counted += int(counted)
        rep.non_finite_out += int(bad_out)
    rep.seconds = time.perf_counter() - t0
    gc.collect()
    end = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    rep.memory_growth_kb = (end - (base if base is not None else end)) / 1024
    return rep


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


# --- LPS datagrams -----------------------------------------------------------------

def lps_inputs(n: int, seed: int = 1):
    rng = random.Random(seed)
    for k in range(n):
        kind = k % 5
        if kind == 0:
            yield bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 120)))
        elif kind == 1:
            vals = [rng.choice(EDGE_NUMBERS + [f"{rng.uniform(-50, 50):.3f}"]) for _ in range(7)]
            yield ",".join(vals[: rng.choice((3, 4, 7, 8))]).encode()
        elif kind == 2:
            keys = ["t", "x", "y", "z", "vx", "vy", "vz"]
            body = ", ".join(f'"{key}": {rng.choice(EDGE_NUMBERS + [str(k * 0.05)])}'
                             for key in keys[: rng.choice((3, 4, 7))])
            yield ("{" + body + "}").encode()
        elif kind == 3:
            yield ("[" * rng.randint(1, 3000)).encode()
        else:  # a real sample, with its time now and then far in the future or past
            t = k * 0.05 + rng.choice([0.0, 0.0, 0.0, 60.0, -1000.0, 1e9])
            yield f'{{"t": {t}, "x": {rng.uniform(-5, 5)}, "y": 1, "z": 1}}'.encode()


def lps_path(n: int) -> Report:
    from apf_gcs.flight.targets import LpsTarget

    feed_target = LpsTarget("127.0.0.1", 0, timeout_s=1e9)
    now = [1000.0]

    def feed(data: bytes):
        before = sum(feed_target.stats.values())
        now[0] += 0.05
        feed_target.feed(data, ("127.0.0.1", 40000), now[0])
        s = feed_target.sample(0.0, now[0])
        bad = s is not None and not _finite((*s.position_enu_m, *s.velocity_enu_m_s))
        return sum(feed_target.stats.values()) > before, bad

    return run("LPS datagrams -> apf-gcs", lps_inputs(n), feed, n)


# --- MAVLink datagrams ---------------------------------------------------------------

def mavlink_inputs(n: int, frames: list[bytes], encoders, seed: int = 1):
    """Random bytes, truncated and corrupted frames, unknown ids, and valid frames of
    garbage values (NaN, infinity, huge)."""
    rng = random.Random(seed)
    for k in range(n):
        kind = k % 6
        f = bytearray(rng.choice(frames))
        if kind == 0:
            yield bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
        elif kind == 1:
            yield bytes(f[: rng.randint(1, len(f) - 1)])
        elif kind == 2:
            f[rng.randrange(10, len(f) - 2)] ^= 1 + rng.getrandbits(7)
            yield bytes(f)
        elif kind == 3:
            f[7:10] = struct.pack("<I", rng.randint(20000, 0xFFFFFF))[:3]
            yield bytes(f)
        elif kind == 4:
            yield bytes([0xFD, rng.getrandbits(8)]) + bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 40)))
        else:
            enc, make = rng.choice(encoders)
            vals = [rng.choice(EDGE_FLOATS + [rng.uniform(-1e3, 1e3)]) for _ in range(8)]
            yield make(enc, rng, vals).pack(enc)


def _vehicle_frames():
    enc = m2.MAVLink(None, 1, 1)
    ms = 1 << 20

    def heartbeat(e, rng, v):
        return e.heartbeat_encode(rng.choice([2, 6, 26]), rng.choice([3, 12, 8]), rng.getrandbits(8),
                                  rng.getrandbits(32), rng.getrandbits(3))

    encoders = [
        (enc, heartbeat),
        (enc, lambda e, rng, v: e.local_position_ned_encode(ms + rng.getrandbits(20), *v[:6])),
        (enc, lambda e, rng, v: e.attitude_encode(ms + rng.getrandbits(20), *v[:6])),
        (enc, lambda e, rng, v: e.command_ack_encode(rng.choice([176, 400, 22, 511, 512]), rng.getrandbits(8))),
        (enc, lambda e, rng, v: e.statustext_encode(rng.getrandbits(3), bytes(rng.getrandbits(8) for _ in range(50)))),
        (enc, lambda e, rng, v: e.param_value_encode(bytes(rng.getrandbits(8) for _ in range(16)), v[0], 9, 1, 0)),
        (enc, lambda e, rng, v: e.home_position_encode(rng.getrandbits(31), rng.getrandbits(31), rng.getrandbits(31),
                                                       *v[:3], v[3:7], *v[5:8])),
        (m2.MAVLink(None, 1, 154), heartbeat),  # a gimbal
        (m2.MAVLink(None, 77, 1), heartbeat),  # another system
    ]
    frames = [make(e, random.Random(0), [0.0] * 8).pack(e) for e, make in encoders]
    return frames, encoders


def gcs_mavlink_path(n: int) -> Report:
    """apf-gcs's reader (one datagram at a time), decoder and flight machine, while tracking."""
    from .fakevehicle import FakeVehicle, StillTarget, config, fly
    from apf_gcs.mavlink import decode as L
    from apf_gcs.flight.machine import Flight, Phase, SendAttitude, SendVelocity
    from apf_gcs.mavlink.peers import DatagramPeers

    flight = Flight(config(duration_s=1e6), StillTarget())
    fly(flight, FakeVehicle("ardupilot"), speedup=10,
        until=lambda f, v: f.phase is Phase.TRACKING and f.stats["setpoints"] > 20)

    import socket

    class Conn:  # what DatagramPeers needs of a pymavlink connection; nothing is read from the socket
        udp_server = True
        mav = m2.MAVLink(None, 255, 190)
        port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        clients: set = set()

    peers = DatagramPeers(Conn(), {1})  # a listening socket's reader, fed by hand
    addr = ("127.0.0.1", 14550)
    peers.datagram(m2.MAVLink(None, 1, 1).heartbeat_encode(2, 3, 0, 4, 3).pack(m2.MAVLink(None, 1, 1)), addr)
    frames, encoders = _vehicle_frames()
    now = [2000.0]

    def feed(data: bytes):
        before = sum(peers.stats.values()) - peers.stats["datagrams"]
        now[0] += 0.001
        for m in peers.datagram(data, addr):
            ev = L.decode(m)
            if ev is not None:
                flight.handle(ev, m.get_srcSystem(), m.get_srcComponent(), now[0])
        flight.tick(now[0])
        bad = False
        for a in flight.take_outbox():
            if isinstance(a, SendVelocity):
                bad |= not _finite((*a.velocity_ned_m_s, a.yaw_rate_ned_rad_s))
            elif isinstance(a, SendAttitude):
                bad |= not _finite((*a.q_wxyz, a.body_yaw_rate_rad_s, a.thrust))
        if flight.phase is Phase.DONE:  # a fuzzed frame ended the flight (a takeover, a lost link): fly again
            fresh = Flight(config(duration_s=1e6), StillTarget())
            fly(fresh, FakeVehicle("ardupilot"), speedup=10, until=lambda f, v: f.phase is Phase.TRACKING)
            flight.__dict__.update(fresh.__dict__)
        return sum(peers.stats.values()) - peers.stats["datagrams"] > before, bad

    return run("MAVLink -> apf-gcs", mavlink_inputs(n, frames, encoders), feed, n)


def gcs_frames():
    """What a ground station sends a vehicle: real frames, and encoders of the same with any values."""
    enc = m2.MAVLink(None, 255, 190)

    def gcs_frame(e, rng, v):
        return rng.choice([
            e.set_position_target_local_ned_encode(0, 1, 1, rng.randint(0, 20), rng.getrandbits(16), *v[:3], *v[3:6],
                                                   0, 0, 0, v[6], v[7]),
            e.set_attitude_target_encode(0, 1, 1, rng.getrandbits(8), v[:4], *v[4:7], v[7]),
            e.command_long_encode(1, 1, rng.choice([400, 176, 22, 21, 511, 512, 520, 0]), 0, *v[:7]),
            e.command_int_encode(1, 1, 0, rng.choice([400, 176, 22, 511]), 0, 0, *v[:4], 0, 0, v[6]),
            e.request_data_stream_encode(1, 1, rng.getrandbits(8), rng.getrandbits(16), rng.getrandbits(8)),
            e.param_set_encode(1, 1, rng.choice([b"SIM_WIND_SPD", b"GUID_TIMEOUT", bytes(16)]), v[0], 9),
            e.param_request_read_encode(1, 1, bytes(rng.getrandbits(7) | 1 for _ in range(16)),
                                        rng.randint(-32768, 32767)),
        ])

    frames = [enc.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc),
              enc.set_position_target_local_ned_encode(0, 1, 1, 1, 1479, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0).pack(enc),
              enc.set_attitude_target_encode(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0.5).pack(enc),
              enc.param_set_encode(1, 1, b"GUID_TIMEOUT", 2.0, 9).pack(enc)]
    return frames, [(enc, gcs_frame)]


def sim_mavlink_path(n: int) -> Report:
    """apf-sim's reader and bridge, one datagram at a time, while it flies."""
    from apf_sim.bridge import Bridge
    from apf_sim.vehicle import Vehicle

    vehicle = Vehicle(dt_s=0.01, seed=0)
    for name in ("SIM_BOOT_S", "SIM_PREARM_S", "SIM_EKF_S"):
        vehicle.params[name].value = 0.0
    bridge = Bridge(vehicle, "udpout:127.0.0.1:9", sysid=1)  # its answers go to the discard port
    bridge.open()
    enc = m2.MAVLink(None, 255, 190)
    dest = bridge.conn.destination_addr
    frames, encoders = gcs_frames()
    assert bridge.peers is not None
    for m in bridge.peers.datagram(enc.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(enc), dest):
        bridge.handle(m)

    def feed(data: bytes):
        before = sum(bridge.stats.values()) + sum(bridge.peers.stats.values()) - bridge.peers.stats["datagrams"]
        for m in bridge.peers.datagram(data, dest):
            bridge.handle(m)
        vehicle.step()
        bad = not _finite((*vehicle.position_enu_m, *vehicle.velocity_enu_m_s, vehicle.yaw_enu_rad))
        after = sum(bridge.stats.values()) + sum(bridge.peers.stats.values()) - bridge.peers.stats["datagrams"]
        return after > before, bad

    try:
        return run("MAVLink -> apf-sim", mavlink_inputs(n, frames, encoders), feed, n)
    finally:
        bridge.close()


# --- files ----------------------------------------------------------------------------

def _mutate_yaml(rng: random.Random, base: str) -> str:
    lines = base.splitlines()
    kind = rng.randrange(6)
    if kind == 0 and lines:  # a number replaced by an edge
        i = rng.randrange(len(lines))
        words = lines[i].split(" ")
        j = rng.randrange(len(words))
        words[j] = rng.choice(EDGE_NUMBERS + [".nan", ".inf", "-.inf", "1e9", "1000000"])
        lines[i] = " ".join(words)
    elif kind == 1 and lines:  # a line lost
        del lines[rng.randrange(len(lines))]
    elif kind == 2:  # deep nesting somewhere
        lines.append("x: " + "[" * rng.randint(10, 5000))
    elif kind == 3 and lines:  # random bytes in a line
        i = rng.randrange(len(lines))
        lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)] + "".join(chr(rng.randint(1, 0x2FF))
                                                                            for _ in range(rng.randint(1, 20)))
    elif kind == 4:
        lines.append(rng.choice(["repeat: 1000000", "repeat: 1e9", "speed_m_s: 5.0e-324", "duration_s: 1e300",
                                 "path: [{recorded: {file: /dev/zero}}]", "path: [{circle: {center_m: [1.0e-320, 0]}}]",
                                 "path: [{figure_eight: {center_m: [0, 0], radius_m: 1, turns: 100000}}]"]))
    else:  # indentation broken
        lines = [(" " * rng.randint(0, 3)) + ln for ln in lines]
    return "\n".join(lines) + "\n"


def mission_path(n: int) -> Report:
    from apf_gcs.core.errors import MissionError
    from apf_gcs.core.mission import load_mission

    bases = [p.read_text() for p in sorted(MISSION_DIR.glob("*.yaml"))]
    rng = random.Random(1)
    tmp = tempfile.TemporaryDirectory(prefix="apf-fuzz-")
    path = Path(tmp.name) / "m.yaml"

    def inputs():
        for _ in range(n):
            yield _mutate_yaml(rng, rng.choice(bases))

    def feed(text: str):
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            traj = load_mission(path)
        except MissionError as exc:
            return "\n" not in str(exc), False
        pos, vel = traj.at(traj.duration_s / 2)
        return True, not _finite((*pos, *vel))

    with tmp:
        return run("mission files", inputs(), feed, n)


def params_path(n: int) -> Report:
    from apf_gcs.core import options
    from apf_gcs.core.errors import ConfigError
    from apf_gcs.tools.config import FlyOptions, elsewhere

    known = options.leaf_map(FlyOptions)
    keys = list(known) + [leaf.opt.flag[2:] for leaf in known.values() if leaf.opt.flag] + ["kyaw", "", "params"]
    rng = random.Random(2)
    tmp = tempfile.TemporaryDirectory(prefix="apf-fuzz-")
    path = Path(tmp.name) / "p.yaml"
    parser = options.parser(FlyOptions, "apf-gcs", "")
    others = elsewhere(FlyOptions)

    def inputs():
        for _ in range(n):
            lines = [f"{rng.choice(keys)}: {rng.choice(EDGE_NUMBERS + ['velocity', 'land', 'lps:h:1', '[1, 2]'])}"
                     for _ in range(rng.randint(1, 4))]
            yield _mutate_yaml(rng, "\n".join(lines)) if rng.random() < 0.3 else "\n".join(lines) + "\n"

    def feed(text: str):
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            values = options.flat(options.resolve(FlyOptions, parser.parse_args(["--params", str(path)]), "apf-gcs",
                                                  [], others))
        except ConfigError as exc:
            return "\n" not in str(exc), False
        nums = [v for v in values.values() if isinstance(v, float)]
        return True, any(math.isnan(v) for v in nums)

    with tmp:
        return run("params files", inputs(), feed, n)


PATHS = {"lps": lps_path, "gcs": gcs_mavlink_path, "sim": sim_mavlink_path, "mission": mission_path,
         "params": params_path}


def totals(reports: list[Report]) -> Counter:
    return Counter({k: sum(getattr(r, k) for r in reports) for k in ("tracebacks", "slow", "non_finite_out")})
