"""``apf-gcs [--connect URL] --mission FILE ...``: fly a vehicle over MAVLink.

Without --connect it starts the bundled apf-sim on a free loopback port and
flies against it (the embedded default). :func:`fly` is the same flight as an
awaitable, for scripts and notebooks (it runs inside an event loop that is
already running, as in a Jupyter cell).
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import os
import secrets
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from apf_gcs import __version__
from . import config
from apf_gcs.core.errors import ApfError, ConfigError, PilotTookOver
from apf_gcs.mavlink.peers import signing_key


def build_parser():
    return config.parser("apf-gcs", "Make a copter follow a moving target with the APF law of Kownacki (2024). "
                         "Subcommands: 'simulate MISSION' (offline), 'paper OUTDIR', 'missions' (the packaged "
                         "ones).", config.FLY)


async def fly_command(argv: list[str]) -> int:
    """The command line's flight: parse, fly, print; returns the exit code."""
    args = build_parser().parse_args(argv)
    notes: list[str] = []
    values = config.resolve(args, config.FLY, notes)
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    if values["check"]:
        return await check_command(values)
    code, summary = await run_flight(values)
    name, log_dir = summary["mission"], summary["log_dir"]
    if values["json"]:
        print(json.dumps(json_safe(summary), allow_nan=False))
    elif "rms_error_m" in summary:
        print(f"{name}: {summary['end_reason']}; RMS {summary['rms_error_m']:.3f} m, p95 "
              f"{summary['p95_error_m']:.3f} m, max {summary['max_error_m']:.3f} m over "
              f"{summary['duration_s']:.0f} s (from {summary['window_from_s']:g} s of tracking); "
              f"{summary['setpoints']} setpoints\n  logs in {log_dir}")
    else:
        print(f"{name}: {summary['end_reason']}; logs in {log_dir}")
    return code


async def fly(mission: str | Path | None = None, **options: Any) -> dict:
    """Fly one tracking flight and return its summary (``summary.json``'s content,
    with ``exit_code``). ``options`` are the command line's, by key (``connect``,
    ``speedup``, ``v_max_m_s``, ``end_action``, ...; see ``apf_gcs.config.OPTIONS``);
    without ``connect`` the bundled apf-sim is flown. A bad option raises
    :class:`ConfigError`; whatever happens in flight is in the summary."""
    values: dict[str, Any] = {o.key: None for o in config.options(config.FLY)}
    for key, value in options.items():
        o = config.BY_KEY.get(key)
        if o is None or config.FLY not in o.scopes:
            raise ConfigError(f"{key}: not an option of a flight (known: {', '.join(values)})")
        values[key] = config._convert(o, value, key) if value is not None else None
    if mission is not None:
        values["mission"] = Path(mission)
    values["quiet"] = True if values["quiet"] is None else values["quiet"]
    for o in config.options(config.FLY):
        if values[o.key] is None:
            values[o.key] = o.default
    _, summary = await run_flight(values)
    return summary


async def run_flight(values: dict[str, Any]) -> tuple[int, dict]:
    """Fly with a resolved configuration; returns (exit code, summary). Writes the
    logs and summary.json whatever the outcome."""
    from apf_gcs.mavlink.link import Link
    from apf_gcs.core.mission import load_mission
    from apf_gcs.flight.config import FlightConfig, wall_timeout_s
    from apf_gcs.flight.session import Session

    from .summary import progress_summary, write_logs
    from apf_gcs.mavlink.stations import Stations
    from apf_gcs.flight.targets import LpsTarget, MavlinkTarget, MissionTarget, Offset, TargetSource

    v = values
    law, scales = config.law_of(v)
    target_spec = v["target"]
    if target_spec[0] == "mavlink" and v["target_sysid"]:
        raise ConfigError("give the MAVLink target's sysid once: --target mavlink:SYSID or --target-sysid")
    if v["target_sysid"] and target_spec[0] == "mission":
        target_spec = ("mavlink", v["target_sysid"])
    traj = load_mission(v["mission"]) if v["mission"] else None
    if target_spec[0] == "mission" and traj is None:
        raise ConfigError("--mission FILE is needed to fly a virtual target (or give --target lps:... / mavlink:...)")
    name = traj.name if traj else target_spec[0]
    started = time.strftime("%Y%m%d-%H%M%S")
    log_dir = (v["log_dir"] or Path("runs") / f"{name}-{started}").resolve()
    speedup = v["speedup"]
    alt_offset = v["alt_offset_m"]
    takeoff = v["takeoff_alt_m"] or max(0.3, (traj.start_m[2] if traj else 1.0) + alt_offset)
    cfg = FlightConfig(
        law=law, scales=scales, law_name=v["law"], preview=config.preview_of(v), output=v["output"] or "velocity",
        airframe=v["airframe"], bundled_sim=not v["connect"],
        multirotor=config.multirotor_of(v), rate_hz=v["rate_hz"], takeoff_alt_m=takeoff,
        end_action=v["end_action"], vehicle_sysid=v["vehicle_sysid"], vehicle_compid=v["vehicle_compid"],
        autopilot=v["autopilot"],
        duration_s=v["duration_s"], speedup=speedup, heartbeat_timeout_s=v["heartbeat_timeout_s"],
        ready_timeout_s=v["ready_timeout_s"], target_timeout_s=v["target_timeout_s"],
        target_lost_end_s=v["target_lost_end_s"], fence=config.fence_of(v), velocity_blend_s=v["velocity_blend_s"],
    )
    url = v["connect"] or "udpin:127.0.0.1:0"
    wanted = {cfg.vehicle_sysid} | ({target_spec[1]} if target_spec[0] == "mavlink" else set())
    key = link_key(v)
    stations = Stations.open(v["forward_to"]) if v["forward_to"] else None
    base = {"mission": name, "log_dir": str(log_dir), "version": __version__, "started": started,
            "config": config.for_summary(v)}
    summary_path = log_dir / "summary.json"
    write_json(summary_path, {**base, "end_reason": "connecting", "exit_code": None})
    try:
        link = await Link.open(url, tlog_path=log_dir / "flight.tlog", wanted_sysids=wanted, signing_key=key)
    except ApfError as exc:  # no link, no flight: the summary says why
        if stations is not None:
            stations.close()
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        summary = {**base, "end_reason": "no vehicle", "error": str(exc), "exit_code": exc.exit_code}
        write_json(summary_path, summary)
        return exc.exit_code, summary
    if stations is not None:
        link.forward(stations, key)
    target: TargetSource
    if target_spec[0] == "mission" and traj is not None:
        target = MissionTarget(traj) if not alt_offset else Offset(MissionTarget(traj), (0.0, 0.0, alt_offset))
    elif target_spec[0] == "lps":
        target = LpsTarget(target_spec[1], target_spec[2], wall_timeout_s(cfg.target_timeout_s, speedup),
                           allow_from=v["lps_from"], clock_rate=speedup)
    else:
        target = MavlinkTarget(link, target_spec[1], wall_timeout_s(cfg.target_timeout_s, speedup),
                               prefer=v["target_message"])
    session = Session(link, cfg, target, traj.duration_s if traj is not None else None,
                      csv_path=log_dir / f"{name}.csv", quiet=v["quiet"])
    session.figure_format = v["figure_format"]
    session.progress = lambda: write_json(summary_path, {**base, **progress_summary(session, name), "exit_code": None})
    sim = None
    code = 0
    try:
        if v["connect"] is None:
            port = link.local_port
            if port is None:
                raise ConfigError(f"cannot tell which port {url} bound for the bundled simulator")
            sim = start_bundled_sim(port, cfg.vehicle_sysid, traj, speedup, v["sim_param"] or [], log_dir, key)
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
    if v["metrics_from_s"] is not None:
        metrics_from = v["metrics_from_s"]
    else:
        metrics_from = traj.start_delay_s if traj is not None and target_spec[0] == "mission" else 0.0
    summary = write_logs(session, log_dir, name, metrics_from)
    summary.update(exit_code=code, **base)
    write_json(summary_path, summary)
    return code, summary


def link_key(v: dict[str, Any]) -> bytes | None:
    """The link's signing key: --signing-key's, or for the bundled sim a fresh one of this run only
    (no other local process gets in), or none."""
    if v["signing_key"]:
        return signing_key(v["signing_key"])
    return secrets.token_bytes(32) if not v["connect"] else None


async def check_command(values: dict[str, Any]) -> int:
    """``apf-gcs --check``: the readiness table; 0 if ready, 4 if not, 3 with no vehicle."""
    from apf_gcs.flight.check import CHECK_LISTEN_S, check, table
    from apf_gcs.mavlink.link import Link

    v = values
    url = v["connect"] or "udpin:127.0.0.1:0"
    key = link_key(v)
    log_dir = (v["log_dir"] or Path("runs") / f"check-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    sim = None
    try:
        link = await Link.open(url, tlog_path=log_dir / "check.tlog", wanted_sysids={v["vehicle_sysid"]},
                               signing_key=key)
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    try:
        if v["connect"] is None:
            sim = start_bundled_sim(link.local_port or 0, v["vehicle_sysid"], None, v["speedup"],
                                    v["sim_param"] or [], log_dir, key)
        readiness = await check(link, v["vehicle_sysid"], v["vehicle_compid"], v["rate_hz"], CHECK_LISTEN_S,
                                v["heartbeat_timeout_s"])
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        link.close()
        if sim is not None:
            stop_process(sim)
    rows = readiness.rows(time.monotonic(), v["rate_hz"])
    ready = readiness.ready(time.monotonic(), v["rate_hz"])
    if v["json"]:
        print(json.dumps(json_safe({"connect": url, "ready": ready, "rows": [r.__dict__ for r in rows]}),
                         allow_nan=False))
    else:
        print(f"apf-gcs --check {v['connect'] or '(the bundled apf-sim)'}:\n{table(rows)}\n"
              + ("ready to fly" if ready else "NOT READY: apf-gcs would wait for the items above, or stop"))
    return 0 if ready else 4


def write_json(path: Path, doc: dict) -> None:
    """Write a JSON file whole or not at all (a kill mid-write leaves the previous one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def json_safe(value):
    """The value with every non-finite float as null: JSON has no NaN or infinity."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def start_bundled_sim(port: int, sysid: int, traj, speedup: float, sim_params: list[str], log_dir: Path,
                      key: bytes | None = None):
    """apf-sim sending to our port, its drone where the mission's drone starts, signing with ``key``."""
    start = traj.drone_start_m if traj else (0.0, 0.0, 0.0)
    cmd = [sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", f"{speedup:g}",
           "--sysid", str(sysid), "--start-at", ",".join(f"{x:g}" for x in start),
           "--start-yaw", "90",  # facing east: ENU yaw 0, as the offline loop starts
           "--exit-with-parent"]
    for item in sim_params:
        cmd += ["--param", item]
    log_dir.mkdir(parents=True, exist_ok=True)
    if key is not None:
        key_path = log_dir / "bundled-sim.key"
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # ours alone to read
        with os.fdopen(fd, "wb") as f:
            f.write(key)
        cmd += ["--signing-key", str(key_path)]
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
