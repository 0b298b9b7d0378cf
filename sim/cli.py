"""apf-sim: the bundled, MAVLink-speaking AR Drone 2.0 simulator.

    apf-sim [--mavlink URL] [--sysid N] [--compid N] [--speedup N] [--seed N]
            [--home LAT,LON,ALT] [--physics-hz HZ] [--param NAME=VALUE ...]
            [--duration S] [--allow-remote] [--start-at E,N,U]
            [--signing-key FILE|passphrase:TEXT] [--sysid-enforce] [--gcs-sysid N]
            [--out URL ...]

It exits 0 on SIGINT or SIGTERM (or after --duration sim seconds), printing one
JSON line of counters to stderr; a bad flag is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import signal
import sys

from apf_gcs.core.argtypes import OneLineParser, number


def _floats(n: int, what: str):
    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        try:
            values = tuple(float(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: not numbers: {text!r}") from None
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{what}: needs {n} finite numbers, got {text!r}")
        return values

    return parse


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), number(minimum=None)(value)


def parse_args(argv):
    from apf_gcs import __version__

    p = OneLineParser(prog="apf-sim", description="AR Drone 2.0 simulator that speaks MAVLink 2 like ArduCopter "
                      "or PX4.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("--mavlink", default="udpout:127.0.0.1:14550",
                   help="pymavlink connection string (udpout:, udpin:, udp:, tcpin:, tcp:)")
    p.add_argument("--sysid", type=int, default=1, choices=range(1, 256), metavar="1..255")
    p.add_argument("--compid", type=int, default=1, choices=range(1, 256), metavar="1..255")
    p.add_argument("--speedup", type=number(), default=1.0, help="sim time runs this many times faster")
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                   help="which autopilot to behave as (modes, boot, arming, failsafes, thrust)")
    p.add_argument("--seed", type=int, default=0, help="seed of the wind and noise generators")
    p.add_argument("--model", choices=("ardrone", "rigid-body"), default="ardrone",
                   help="what flies: the paper's identified AR Drone 2.0 model (a tilt is a speed), or a 1.5 kg "
                        "rigid-body multirotor (the paper's eqs. 1-10; a tilt is an acceleration)")
    p.add_argument("--home", type=_floats(3, "--home"), default=None, help="home LAT,LON,ALT (deg, deg, m MSL)")
    p.add_argument("--physics-hz", type=number(), default=100.0, help="fixed physics rate (100)")
    p.add_argument("--param", type=_param, action="append", default=[], help="initial parameter NAME=VALUE")
    p.add_argument("--duration", type=number(), default=None, help="stop after this many sim seconds")
    p.add_argument("--start-at", type=_floats(3, "--start-at"), default=(0.0, 0.0, 0.0),
                   help="start position E,N,U in m (U = 0: on the ground)")
    p.add_argument("--start-yaw", type=number(minimum=-360), default=0.0,
                   help="start heading, deg clockwise from north (0, as ArduCopter SITL)")
    p.add_argument("--mission", type=str, default=None,
                   help="fly this mission file by itself from boot (a moving target for apf-gcs to follow)")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop when the process that started it is gone (apf-gcs uses this for its bundled sim)")
    p.add_argument("--allow-remote", action="store_true", help="allow binding to a non-loopback address")
    p.add_argument("--signing-key", default=None, metavar="FILE|passphrase:TEXT",
                   help="MAVLink 2 signing: sign what is sent, drop unsigned or badly signed frames "
                        "(FILE: 32 raw bytes or 64 hex digits)")
    p.add_argument("--sysid-enforce", action="store_true",
                   help="obey only the GCS system id (--gcs-sysid), as ArduPilot's SYSID_ENFORCE")
    p.add_argument("--gcs-sysid", type=int, default=255, choices=range(1, 256), metavar="1..255",
                   help="the GCS's system id (ArduPilot's SYSID_MYGCS; 255)")
    p.add_argument("--out", action="append", default=[], metavar="URL",
                   help="a ground station to copy everything sent to, and to obey, repeatable "
                        "(udpout:127.0.0.1:14550 for QGroundControl)")
    args = p.parse_args(argv)
    if not 0.01 <= args.speedup <= 1000:
        p.error(f"argument --speedup: must be in 0.01..1000, got {args.speedup:g}")
    if not 10 <= args.physics_hz <= 1000:
        p.error(f"argument --physics-hz: must be in 10..1000, got {args.physics_hz:g}")
    return p, args


def main(argv: list[str] | None = None) -> int:
    from .autopilots import make_bridge, make_vehicle
    from .bridge import Home, check_loopback, summary
    from .vehicle import Landed

    p, args = parse_args(sys.argv[1:] if argv is None else argv)
    vehicle = make_vehicle(args.autopilot, dt_s=1.0 / args.physics_hz, seed=args.seed, model=args.model)
    for name, value in args.param:
        param = vehicle.params.get(name)
        if param is None:
            return p.error(f"argument --param: unknown parameter {name!r} (known: {', '.join(vehicle.params)})")
        if not param.lo <= value <= param.hi:
            p.error(f"argument --param: {name} must be in {param.lo:g}..{param.hi:g}, got {value:g}")
        param.value = value
    from apf_gcs.core.frames import yaw_ned_to_enu

    vehicle.body.reset(args.start_at, yaw_ned_to_enu(math.radians(args.start_yaw)))
    if args.start_at[2] > 0:
        vehicle.landed = Landed.IN_AIR
    if args.mission:
        from apf_gcs.core.errors import MissionError
        from apf_gcs.core.mission import load_mission

        try:
            vehicle.fly_trajectory(load_mission(args.mission))
        except MissionError as exc:
            print(f"apf-sim: error: {exc}", file=sys.stderr)
            return 2
    from apf_gcs.core.errors import ConfigError
    from apf_gcs.mavlink.peers import signing_key
    from apf_gcs.mavlink.stations import Stations

    try:
        if not args.allow_remote:
            for url in [args.mavlink, *args.out]:
                check_loopback(url)
        key = signing_key(args.signing_key) if args.signing_key else None
        stations = Stations.open(args.out) if args.out else None
        bridge = make_bridge(vehicle, args.mavlink, sysid=args.sysid, compid=args.compid, speedup=args.speedup,
                             home=Home(*args.home) if args.home else Home(), signing_key=key,
                             sysid_enforce=args.sysid_enforce, gcs_sysid=args.gcs_sysid, stations=stations)
        bridge.open()
    except OSError as exc:  # the address in use, or not ours to bind: name it
        print(f"apf-sim: error: cannot open {args.mavlink}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except (ValueError, ConfigError) as exc:
        print(f"apf-sim: error: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        bridge.stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    # Everything imported so far (pymavlink's dialect, numpy, scipy: ~100k objects) is
    # permanent: keep it out of the collector, whose full passes over it took ~26 ms
    # and showed as telemetry jitter.
    gc.freeze()
    if args.exit_with_parent:
        parent = os.getppid()
        bridge.watchdog = lambda: os.getppid() == parent  # re-parented: our parent died
    try:
        bridge.run(args.duration)
    finally:
        bridge.close()
        print(f"apf-sim: stats {json.dumps(summary(bridge))}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
