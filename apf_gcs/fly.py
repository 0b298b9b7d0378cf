"""``apf-gcs [--connect URL] --mission FILE ...``: fly a vehicle over MAVLink.

Without --connect it starts the bundled apf-sim on a free loopback port and
flies against it (the embedded default).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import math
import subprocess
import sys
import time
from pathlib import Path

from .cli import OneLineParser, add_law_options, apply_params_file, law_from_args, number
from .errors import ApfError, ConfigError, PilotTookOver


def _rate(text: str) -> float:
    value = number()(text)
    if not 10.0 <= value <= 100.0:
        raise ValueError(f"must be in 10..100 Hz, got {text!r}")
    return value


def _speedup(text: str) -> float:
    value = number()(text)
    if not 0.01 <= value <= 1000.0:
        raise ValueError(f"must be in 0.01..1000, got {text!r}")
    return value


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 255:
        raise ValueError(f"must be in 1..255, got {value}")
    return value


def _target(text: str) -> tuple:
    """mission | lps:HOST:PORT | mavlink:SYSID"""
    kind, _, rest = text.partition(":")
    if kind == "mission" and not rest:
        return ("mission",)
    if kind == "lps":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ValueError(f"expected lps:HOST:PORT, got {text!r}")
        return ("lps", host, int(port))
    if kind == "mavlink":
        return ("mavlink", _sysid(rest))
    raise ValueError(f"expected mission, lps:HOST:PORT or mavlink:SYSID, got {text!r}")


def _sim_param(text: str) -> str:
    """NAME=VALUE for the bundled apf-sim, checked here against its own table."""
    from sim.vehicle import default_params

    name, sep, value = text.partition("=")
    params = default_params()
    if not sep or name not in params:
        raise ValueError(f"expected NAME=VALUE with NAME one of {', '.join(params)}, got {text!r}")
    v = number(minimum=None)(value) if value else math.nan
    if not params[name].lo <= v <= params[name].hi:
        raise ValueError(f"{name} must be in {params[name].lo:g}..{params[name].hi:g}, got {value!r}")
    return f"{name}={v!r}"


def _wrap(fn):
    """argparse shows a ValueError's own words only for ArgumentTypeError."""
    import argparse

    def parse(text):
        try:
            return fn(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = fn.__name__
    return parse


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="apf-gcs", description="Make a copter follow a moving target with the APF law of "
                      "Kownacki (2024). Subcommands: 'simulate MISSION' (offline), 'paper OUTDIR'.")
    p.add_argument("--connect", default=None,
                   help="pymavlink connection string of the vehicle (udp:127.0.0.1:14550, tcp:HOST:PORT, "
                        "/dev/ttyACM0,115200); without it the bundled apf-sim is started")
    p.add_argument("--mission", type=Path, default=None, help="mission YAML: the virtual target and its timeline")
    p.add_argument("--target", type=_wrap(_target), default=None,
                   help="mission (default), lps:HOST:PORT (a UDP position feed) or mavlink:SYSID")
    p.add_argument("--target-message", default=None,
                   choices=("auto", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "FOLLOW_TARGET"),
                   help="what a MAVLink target is followed from (auto: local position if it has one)")
    p.add_argument("--speedup", type=_wrap(_speedup), default=None,
                   help="bundled sim: run this many times faster; --connect: the vehicle's speed-up, for timeouts")
    add_law_options(p)
    p.add_argument("--output", choices=("velocity", "attitude"), default=None,
                   help="velocity: SET_POSITION_TARGET_LOCAL_NED (default); attitude: SET_ATTITUDE_TARGET")
    p.add_argument("--rate", dest="rate_hz", type=_wrap(_rate), default=None, help="control rate, 10..100 Hz (20)")
    p.add_argument("--takeoff-alt", dest="takeoff_alt_m", type=number(minimum=0.2), default=None,
                   help="take-off altitude, m (default: the mission target's start altitude, at least 0.3)")
    p.add_argument("--end", dest="end_action", choices=("hold", "land"), default=None,
                   help="at the end: hold (LOITER, default) or land")
    p.add_argument("--autopilot", choices=("auto", "ardupilot", "px4"), default=None,
                   help="the vehicle's autopilot (auto: from its HEARTBEAT; another autopilot is an error)")
    p.add_argument("--alt-offset", dest="alt_offset_m", type=number(minimum=None), default=None,
                   help="lift the mission target (and the take-off) by this many m (PX4's height estimate "
                        "wanders: fly its missions about 2.5 m up)")
    p.add_argument("--ready-timeout", type=number(minimum=1.0), default=None,
                   help="s of vehicle time for the vehicle to become ready to arm (boot, EKF, pre-arm; 120)")
    p.add_argument("--sysid", dest="vehicle_sysid", type=_wrap(_sysid), default=None, help="vehicle system id (1)")
    p.add_argument("--target-sysid", type=_wrap(_sysid), default=None, help="the MAVLink target's system id")
    p.add_argument("--duration", dest="duration_s", type=number(), default=None,
                   help="tracking time, s of vehicle time (default: the mission's duration_s)")
    p.add_argument("--heartbeat-timeout", type=number(), default=None, help="s to wait for the vehicle (10)")
    p.add_argument("--target-timeout", type=number(), default=None,
                   help="s without a fresh target sample before holding (1.0)")
    p.add_argument("--target-lost-end", type=number(), default=None,
                   help="s of a lost target before ending the flight (10)")
    p.add_argument("--metrics-from", type=number(), default=None,
                   help="summary metrics from this tracking time on, s (default: the mission's start_delay_s, or 0)")
    p.add_argument("--log-dir", type=Path, default=None, help="where the .tlog, CSV and PNG go (runs/<name>-<time>)")
    p.add_argument("--sim-param", type=_wrap(_sim_param), action="append", default=None, metavar="NAME=VALUE",
                   help="bundled sim: set one of its parameters (wind, noise, ...), repeatable")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object at the end")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    return p


def cmd_fly(argv: list[str]) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    apply_params_file(p, args)
    law, scales = law_from_args(args)
    return asyncio.run(fly(args, law, scales))


async def fly(args, law, scales) -> int:
    from .link import Link
    from .mission import load_mission
    from .session import FlightConfig, Session, wall_timeout_s, write_logs
    from .targets import LpsTarget, MavlinkTarget, MissionTarget, Offset

    target_spec = args.target or ("mission",)
    if target_spec[0] == "mavlink" and args.target_sysid:
        raise ConfigError("give the MAVLink target's sysid once: --target mavlink:SYSID or --target-sysid")
    if args.target_sysid and target_spec[0] == "mission" and args.target is None:
        target_spec = ("mavlink", args.target_sysid)
    traj = load_mission(args.mission) if args.mission else None
    if target_spec[0] == "mission" and traj is None:
        raise ConfigError("--mission FILE is needed to fly a virtual target (or give --target lps:... / mavlink:...)")
    name = traj.name if traj else target_spec[0]
    log_dir = args.log_dir or Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    speedup = args.speedup if args.speedup is not None else 1.0
    alt_offset = args.alt_offset_m or 0.0
    takeoff = args.takeoff_alt_m or max(0.3, (traj.start_m[2] if traj else 1.0) + alt_offset)
    cfg = FlightConfig(
        law=law, scales=scales, output=args.output or "velocity", rate_hz=args.rate_hz or 20.0,
        takeoff_alt_m=takeoff, end_action=args.end_action or "hold", vehicle_sysid=args.vehicle_sysid or 1,
        autopilot=args.autopilot or "auto", duration_s=args.duration_s, speedup=speedup,
        heartbeat_timeout_s=args.heartbeat_timeout or 10.0, ready_timeout_s=args.ready_timeout or 120.0,
        target_timeout_s=args.target_timeout or 1.0, target_lost_end_s=args.target_lost_end or 10.0,
    )
    url = args.connect or "udpin:127.0.0.1:0"
    link = await Link.open(url, tlog_path=log_dir / "flight.tlog")
    if target_spec[0] == "mission":
        target = MissionTarget(traj) if not alt_offset else Offset(MissionTarget(traj), (0.0, 0.0, alt_offset))
    elif target_spec[0] == "lps":
        target = LpsTarget(target_spec[1], target_spec[2], wall_timeout_s(cfg.target_timeout_s, speedup))
    else:
        target = MavlinkTarget(link, target_spec[1], wall_timeout_s(cfg.target_timeout_s, speedup),
                               prefer=args.target_message or "auto")
    session = Session(link, cfg, target, traj.duration_s if traj is not None else None,
                      csv_path=log_dir / f"{name}.csv", quiet=args.quiet)
    sim = None
    code = 0
    try:
        if args.connect is None:
            sim = start_bundled_sim(link.local_port, cfg, traj, speedup, args.sim_param or [], log_dir)
            session.peer_gone = lambda: sim_exit_reason(sim, log_dir / "apf-sim.log")
        gc.freeze()  # the imported modules are permanent: spare the control loop full GC passes (~26 ms)
        try:
            outcome = await session.run()
            code = outcome.exit_code
            if isinstance(outcome.error, PilotTookOver):
                print(f"apf-gcs: {outcome.error}", file=sys.stderr)
            elif outcome.error is not None and code not in (6, 130):
                print(f"apf-gcs: error: {outcome.error}", file=sys.stderr)
        except ApfError as exc:
            print(f"apf-gcs: error: {exc}", file=sys.stderr)
            code = exc.exit_code
    finally:
        link.close()
        if sim is not None:
            stop_process(sim)
    if args.metrics_from is not None:
        metrics_from = args.metrics_from
    else:
        metrics_from = traj.start_delay_s if traj is not None and target_spec[0] == "mission" else 0.0
    summary = write_logs(session, log_dir, name, metrics_from)
    summary["exit_code"] = code
    (log_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary))
    elif "rms_error_m" in summary:
        print(f"{name}: {summary['end_reason']}; RMS {summary['rms_error_m']:.3f} m, p95 "
              f"{summary['p95_error_m']:.3f} m, max {summary['max_error_m']:.3f} m over "
              f"{summary['duration_s']:.0f} s; {summary['setpoints']} setpoints\n  logs in {log_dir}")
    else:
        print(f"{name}: {summary['end_reason']}; logs in {log_dir}")
    return code


def start_bundled_sim(port: int, cfg, traj, speedup: float, sim_params: list[str], log_dir: Path):
    """apf-sim sending to our port, its drone where the mission's drone starts."""
    start = traj.drone_start_m if traj else (0.0, 0.0, 0.0)
    cmd = [sys.executable, "-m", "sim", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", f"{speedup:g}",
           "--sysid", str(cfg.vehicle_sysid), "--start-at", ",".join(f"{x:g}" for x in start),
           "--start-yaw", "90",  # facing east: ENU yaw 0, as the offline loop starts
           "--exit-with-parent"]
    for item in sim_params:
        cmd += ["--param", item]
    log_dir.mkdir(parents=True, exist_ok=True)
    err = (log_dir / "apf-sim.log").open("w")
    # its own session: a Ctrl-C in the terminal reaches apf-gcs only, which then
    # ends the flight properly and stops the simulator itself
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def sim_exit_reason(proc, log: Path) -> str | None:
    """None while the bundled simulator runs; else why it stopped (its last line)."""
    if proc.poll() is None:
        return None
    lines = log.read_text(errors="replace").strip().splitlines() if log.exists() else []
    return f"the bundled apf-sim exited with code {proc.returncode}" + (f": {lines[-1]}" if lines else "")


def stop_process(proc, timeout_s: float = 5.0) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout_s)
