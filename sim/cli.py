"""apf-sim: the bundled, MAVLink-speaking AR Drone 2.0 simulator.

    apf-sim [--mavlink URL] [--autopilot ardupilot|px4] [--model ardrone|rigid-body] ...

(every option: ``apf-sim --help``, or docs/reference.md; they are :class:`SimOptions`).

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
from dataclasses import dataclass

from apf_gcs.core import options
from apf_gcs.core.argtypes import in_range, mavlink_id, number, show_speedup, speedup_or_max
from apf_gcs.core.options import option

from .autopilots import AUTOPILOTS
from .bodies import MODELS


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


@dataclass(frozen=True)
class SimOptions:
    """``apf-sim``: one simulated vehicle behind one MAVLink connection."""

    mavlink: str = option("--mavlink", "udpout:127.0.0.1:14550", "pymavlink connection string (udpout:, udpin:, "
                          "udp:, tcpin:, tcp:)")
    sysid: int = option("--sysid", 1, "its MAVLink system id", parse=mavlink_id)
    compid: int = option("--compid", 1, "its MAVLink component id", parse=mavlink_id)
    speedup: float = option("--speedup", 1.0, "sim time runs this many times faster (with --lockstep: at most; "
                            "max: as fast as the controller answers)", parse=speedup_or_max, show=show_speedup)
    lockstep: bool = option("--lockstep", False, "each physics step whose telemetry went out waits (at most "
                            "--lockstep-timeout) for the controller's answer to its TIMESYNC: the controller sets the "
                            "pace, and the same flight is flown however busy the machine (docs/simulator.md)",
                            switch=True)
    lockstep_timeout_s: float = option("--lockstep-timeout", 1.0, "the longest wait for the controller's answer, "
                                       "in wall seconds; then the step goes on with the last setpoint, counted",
                                       parse=in_range(0.01, 60.0, "s"), unit="s")
    autopilot: str = option("--autopilot", "ardupilot", "which autopilot to behave as (modes, boot, arming, "
                            "failsafes, thrust)", choices=AUTOPILOTS)
    seed: int = option("--seed", 0, "seed of the wind and noise generators", parse=int)
    model: str = option("--model", "ardrone", "what flies: the paper's identified AR Drone 2.0 model (a tilt is a "
                        "speed), or a 1.5 kg rigid-body multirotor (the paper's eqs. 1-10; a tilt is an "
                        "acceleration)", choices=MODELS)
    home: tuple[float, float, float] | None = option("--home", None, "home LAT,LON,ALT (deg, deg, m MSL)",
                                                     parse=_floats(3, "--home"),
                                                     default_doc="ArduPilot SITL's, -35.363261,149.165230,584")
    physics_hz: float = option("--physics-hz", 100.0, "fixed physics rate", parse=in_range(10.0, 1000.0, "Hz"),
                               unit="Hz")
    param: tuple[tuple[str, float], ...] = option("--param", (), "initial parameter NAME=VALUE, repeatable",
                                                  parse=_param, repeatable=True)
    duration_s: float | None = option("--duration", None, "stop after this many sim seconds", parse=number(),
                                      unit="s")
    start_at: tuple[float, float, float] = option("--start-at", (0.0, 0.0, 0.0), "start position E,N,U (U = 0: on "
                                                  "the ground)", parse=_floats(3, "--start-at"), unit="m",
                                                  default_doc="0,0,0")
    start_yaw_deg: float = option("--start-yaw", 0.0, "start heading, clockwise from north (0, as ArduCopter SITL)",
                                  parse=number(minimum=-360), unit="deg")
    mission: str | None = option("--mission", None, "fly this mission file by itself from boot (a moving target for "
                                 "apf-gcs to follow)")
    exit_with_parent: bool = option("--exit-with-parent", False, "stop when the process that started it is gone "
                                    "(apf-gcs uses this for its bundled sim)", switch=True)
    allow_remote: bool = option("--allow-remote", False, "allow binding to a non-loopback address", switch=True)
    signing_key: str | None = option("--signing-key", None, "MAVLink 2 signing: sign what is sent, drop unsigned "
                                     "or badly signed frames (FILE: 32 raw bytes or 64 hex digits; or "
                                     "passphrase:TEXT)")
    sysid_enforce: bool = option("--sysid-enforce", False, "obey only the GCS system id (--gcs-sysid), as "
                                 "ArduPilot's SYSID_ENFORCE", switch=True)
    gcs_sysid: int = option("--gcs-sysid", 255, "the GCS's system id (ArduPilot's SYSID_MYGCS)", parse=mavlink_id)
    out: tuple[str, ...] = option("--out", (), "a ground station to copy everything sent to, and to obey, "
                                  "repeatable (udpout:127.0.0.1:14550 for QGroundControl)", repeatable=True)


def build_parser():
    from apf_gcs import __version__

    return options.parser(SimOptions, "apf-sim", "AR Drone 2.0 simulator that speaks MAVLink 2 like ArduCopter or "
                          "PX4.", __version__)


def parse_args(argv):
    p = build_parser()
    return p, options.resolve(SimOptions, p.parse_args(argv), "apf-sim")


def main(argv: list[str] | None = None) -> int:
    from .autopilots import make_bridge, make_vehicle
    from .bridge import Home, check_loopback, summary
    from .vehicle import Landed

    p, opts = parse_args(sys.argv[1:] if argv is None else argv)
    vehicle = make_vehicle(opts.autopilot, dt_s=1.0 / opts.physics_hz, seed=opts.seed, model=opts.model)
    for name, value in opts.param:
        param = vehicle.params.get(name)
        if param is None:
            return p.error(f"argument --param: unknown parameter {name!r} (known: {', '.join(vehicle.params)})")
        if not param.lo <= value <= param.hi:
            p.error(f"argument --param: {name} must be in {param.lo:g}..{param.hi:g}, got {value:g}")
        param.value = value
    from apf_gcs.core.frames import yaw_ned_to_enu

    vehicle.body.reset(opts.start_at, yaw_ned_to_enu(math.radians(opts.start_yaw_deg)))
    if opts.start_at[2] > 0:
        vehicle.landed = Landed.IN_AIR
    if opts.mission:
        from apf_gcs.core.errors import MissionError
        from apf_gcs.core.mission import load_mission

        try:
            vehicle.fly_trajectory(load_mission(opts.mission))
        except MissionError as exc:
            print(f"apf-sim: error: {exc}", file=sys.stderr)
            return 2
    from apf_gcs.core.errors import ConfigError
    from apf_gcs.mavlink.peers import signing_key
    from apf_gcs.mavlink.stations import Stations

    try:
        if not opts.allow_remote:
            for url in [opts.mavlink, *opts.out]:
                check_loopback(url)
        key = signing_key(opts.signing_key) if opts.signing_key else None
        stations = Stations.open(opts.out) if opts.out else None
        bridge = make_bridge(vehicle, opts.mavlink, sysid=opts.sysid, compid=opts.compid, speedup=opts.speedup,
                             home=Home(*opts.home) if opts.home else Home(), signing_key=key,
                             sysid_enforce=opts.sysid_enforce, gcs_sysid=opts.gcs_sysid, stations=stations)
        if math.isinf(opts.speedup) and not opts.lockstep:
            raise ValueError("--speedup max needs --lockstep (the controller then sets the pace)")
        if opts.lockstep:
            from .lockstep import Lockstep

            bridge.lockstep = Lockstep(bridge, opts.lockstep_timeout_s)
        bridge.open()
    except OSError as exc:  # the address in use, or not ours to bind: name it
        print(f"apf-sim: error: cannot open {opts.mavlink}: {exc.strerror or exc}", file=sys.stderr)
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
    if opts.exit_with_parent:
        # the parent as it said itself (APF_PARENT_PID: apf-gcs's), else as we find it: one that died while we
        # started has re-parented us already, and must not be taken for the parent
        parent = int(os.environ.get("APF_PARENT_PID") or os.getppid())
        bridge.watchdog = lambda: os.getppid() == parent  # re-parented: our parent died
    try:
        bridge.run(opts.duration_s)
    finally:
        bridge.close()
        print(f"apf-sim: stats {json.dumps(summary(bridge))}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
