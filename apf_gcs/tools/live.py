"""``apf-gcs [--connect URL] --mission FILE ...``: fly a vehicle over MAVLink.

Without --connect it starts the bundled apf-sim on a free loopback port and
flies against it (the embedded default). :func:`fly` is the same flight as an
awaitable, for scripts and notebooks (it runs inside an event loop that is
already running, as in a Jupyter cell). Both take their options as
:class:`~apf_gcs.tools.config.FlyOptions` and fly through :func:`run_flight`.
"""

from __future__ import annotations

import gc
import json
import math
import secrets
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from apf_gcs import __version__
from apf_gcs.core import options
from apf_gcs.core.errors import ApfError, ConfigError, PilotTookOver
from apf_gcs.core.kinds import EndAction
from apf_gcs.flight.specs import LpsSpec, MavlinkSpec, MissionSpec, MocapSpec
from apf_gcs.mavlink.peers import signing_key

from .bundled import sim_exit_reason, start_bundled_sim, stop_process
from .config import FlyOptions, elsewhere
from .recording import INSTALL, Recording, available
from .summary import json_safe, margin_entered, write_json

DESCRIPTION = ("Make a copter follow a moving target with the APF law of Kownacki (2024). Subcommands: "
               "'formation MISSION [--connect URL ...]' (several vehicles), 'simulate MISSION' (offline), "
               "'tune MISSION', 'paper OUTDIR', 'missions' (the packaged ones).")


def build_parser():
    return options.parser(FlyOptions, "apf-gcs", DESCRIPTION, __version__)


async def fly_command(argv: list[str]) -> int:
    """The command line's flight: parse, fly, print; returns the exit code."""
    notes: list[str] = []
    opts = options.resolve(FlyOptions, build_parser().parse_args(argv), "apf-gcs", notes, elsewhere(FlyOptions))
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    if opts.check:
        return await check_command(opts)
    code, summary = await run_flight(opts)
    name, log_dir = summary["mission"], summary["log_dir"]
    if opts.json:
        print(json.dumps(json_safe(summary), allow_nan=False))
    elif "rms_error_m" in summary:
        sched = summary.get("schedule") or {}
        late = f", {sched['late_periods']} of {sched['periods']} periods late" if sched.get("periods") else ""
        caveat = " (not a measurement: the schedule slipped)" if sched.get("slipped") else ""
        print(f"{name}: {summary['end_reason']}; RMS {summary['rms_error_m']:.3f} m, p95 "
              f"{summary['p95_error_m']:.3f} m, max {summary['max_error_m']:.3f} m over "
              f"{summary['duration_s']:.0f} s (from {summary['window_from_s']:g} s of tracking){caveat}; "
              f"{summary['setpoints']} setpoints{late}\n  logs in {log_dir}")
    else:
        print(f"{name}: {summary['end_reason']}; logs in {log_dir}")
    return code


async def fly(mission: str | Path | None = None, *, source=None, **kwargs: Any) -> dict:
    """Fly one tracking flight and return its summary (``summary.json``'s content,
    with ``exit_code``). ``kwargs`` are the command line's options, by key
    (``connect``, ``speedup``, ``v_max_m_s``, ``end_action``, ...; docs/reference.md);
    without ``connect`` the bundled apf-sim is flown. ``source``: a target source
    of your own (``flight.targets.TargetSource``, docs/extending.md), flown as a
    feed's target is, in place of ``--target``'s. A bad option raises
    :class:`ConfigError`; whatever happens in flight is in the summary."""
    opts = options.from_values(FlyOptions, kwargs, "a flight")
    if mission is not None:
        opts = replace(opts, mission=Path(mission))
    if "quiet" not in kwargs:
        opts = replace(opts, quiet=True)
    _, summary = await run_flight(opts, source)
    return summary


@dataclass(frozen=True)
class OwnSpec:
    """A target source handed to ``fly``, by its name: a feed's target, as far as the flight goes."""

    name: str

    def __str__(self) -> str:
        return self.name


def flight_target(opts: FlyOptions):
    """The target's spec, --target-sysid folded in."""
    spec = opts.target
    if opts.target_sysid:
        if isinstance(spec, MavlinkSpec):
            raise ConfigError("give the MAVLink target's sysid once: --target mavlink:SYSID or --target-sysid")
        if isinstance(spec, MissionSpec):
            spec = MavlinkSpec(opts.target_sysid)
    return spec


# FlightConfig's fields that an option of the same name does not give as it is: made from the options below
MADE_FIELDS = frozenset({"law", "output", "airframe", "takeoff_alt_m", "end_action", "set_failsafe_params", "signed",
                         "policy"})


def copied_options(opts: FlyOptions) -> dict:
    """The options (their groups' too) that FlightConfig has a field of the same name and meaning for, as
    given: the rate, the ids, the timeouts, the limits, the schedule's and the pose's bounds..."""
    from dataclasses import fields

    from apf_gcs.flight.config import FlightConfig

    own = {f.name for f in fields(FlightConfig)} - MADE_FIELDS
    return {k: v for k, v in options.flat(opts).items() if k in own}


def flight_config(opts: FlyOptions, takeoff_alt_m: float, obstacles: tuple = (), avoid_gains: dict | None = None):
    """The flight machine's configuration from the command's options (``obstacles``: the mission's, in its
    own frame: lifted here by --alt-offset, as its path is; ``avoid_gains``: its ``avoidance``)."""
    from apf_gcs.core.kinds import Airframe, LawName, Output
    from apf_gcs.core.shapes import translated
    from apf_gcs.flight.config import FlightConfig

    law = opts.law
    name, output, why = opts.law_and_output()
    env, lim = opts.envelope, opts.limits
    return FlightConfig(
        **copied_options(opts),
        law=law.params(), scales=law.scales(), law_name=LawName(name), preview=opts.stage.preview(law, name),
        output=Output(output), airframe=Airframe(opts.airframe), bundled_sim=not opts.connect,
        signed=opts.signing_key is not None or not opts.connect, policy=law.policy(),
        multirotor=opts.stage.multirotor(name), takeoff_alt_m=takeoff_alt_m, end_action=end_action(opts),
        fence=opts.fence.fence(), watchdog=env.watchdog(), battery=env.battery(),
        choice=f"law {name}, {output} output: {why}", landing=opts.landing.params(),
        indoor=opts.pose.pose_source is not None,
        # (the bundled simulator is apf-gcs's own: its timeout is set as any other of its settings)
        set_failsafe_params=lim.set_failsafe_params or not opts.connect,
        obstacles=tuple(translated(ob, (0.0, 0.0, opts.alt_offset_m)) for ob in obstacles), avoid_gains=avoid_gains)


def end_action(opts: FlyOptions) -> EndAction:
    """--end, except that on --vehicle-pose a hold becomes a landing: apf-gcs is then the vehicle's only
    source of position, and it stops forwarding it when it exits (a held vehicle would be left blind)."""
    if opts.pose.pose_source is not None and opts.end_action == EndAction.HOLD:
        print("apf-gcs: note: --vehicle-pose: the flight ends landed, not held (the pose stops with apf-gcs)",
              file=sys.stderr)
        return EndAction.LAND
    return EndAction(opts.end_action)


def feed_source(spec, link, opts: FlyOptions):
    """A feed's target source (``--target lps:/mocap:/mavlink:``), fresh for --target-timeout; ``link``: the
    one a MAVLink target is heard on."""
    from apf_gcs.flight.config import wall_timeout_s
    from apf_gcs.flight.targets import LpsTarget, MavlinkTarget

    timeout = wall_timeout_s(opts.target_timeout_s, opts.speedup)
    if isinstance(spec, LpsSpec):
        return LpsTarget(spec.host, spec.port, timeout, allow_from=opts.lps_from, clock_rate=opts.speedup,
                         frame=opts.pose.pose_frame)
    if isinstance(spec, MocapSpec):
        from apf_gcs.flight.pose import MocapFeed

        return MocapFeed(spec.system, spec.host, spec.body, timeout, clock_rate=opts.speedup,
                         frame=opts.pose.pose_frame)
    return MavlinkTarget(link, spec.sysid, timeout, prefer=opts.target_message, clock_rate=opts.speedup)


def target_source(spec, traj, link, opts: FlyOptions, cfg, source=None):
    """The flight's target: the mission's point, a feed's, or ``source`` (``fly``'s), lifted by --alt-offset and,
    for a landing on it, flown the approach height above it."""
    from apf_gcs.flight.targets import AbovePad, MissionTarget, Offset, TargetSource

    base: TargetSource
    if source is not None:
        base = source
    else:
        base = MissionTarget(traj) if isinstance(spec, MissionSpec) else feed_source(spec, link, opts)
    if opts.alt_offset_m:
        base = Offset(base, (0.0, 0.0, opts.alt_offset_m))
    return AbovePad(base, cfg.landing.approach_m) if cfg.end_action == EndAction.LAND_ON_TARGET else base


def pose_source(opts: FlyOptions, target_spec):
    """The vehicle's own pose feed (``--vehicle-pose``), or None."""
    from apf_gcs.flight.config import wall_timeout_s
    from apf_gcs.flight.pose import MocapFeed
    from apf_gcs.flight.specs import LpsSpec
    from apf_gcs.flight.targets import LpsTarget

    spec, frame = opts.pose.pose_source, opts.pose.pose_frame
    if spec is None:
        return None
    timeout = wall_timeout_s(opts.pose.pose_timeout_s, opts.speedup)
    if isinstance(spec, LpsSpec):
        if isinstance(target_spec, LpsSpec) and target_spec.port == spec.port:
            raise ConfigError(f"--target and --vehicle-pose both listen on port {spec.port}: give each its own")
        return LpsTarget(spec.host, spec.port, timeout, allow_from=opts.lps_from, clock_rate=opts.speedup,
                         frame=frame)
    return MocapFeed(spec.system, spec.host, spec.body, timeout, clock_rate=opts.speedup, frame=frame)


async def run_flight(opts: FlyOptions, source=None) -> tuple[int, dict]:
    """Fly with resolved options (and ``source``, a target source in place of --target's: ``fly``); returns
    (exit code, summary). Writes the logs and summary.json whatever the outcome."""
    from apf_gcs.core.mission import load_mission
    from apf_gcs.flight.session import Session
    from apf_gcs.mavlink.link import Link
    from apf_gcs.mavlink.stations import Stations

    from .summary import progress_summary, write_logs

    spec = flight_target(opts) if source is None else OwnSpec(source.name)
    traj = load_mission(opts.mission) if opts.mission else None
    if isinstance(spec, MissionSpec) and traj is None:
        raise ConfigError("--mission FILE is needed to fly a virtual target (or give --target lps:... / mavlink:...)")
    name = traj.name if traj else str(spec).split(":")[0].replace(" ", "-")
    started = time.strftime("%Y%m%d-%H%M%S")
    log_dir = (opts.log_dir or Path("runs") / f"{name}-{started}").resolve()
    on_pad = opts.end_action == EndAction.LAND_ON_TARGET  # the vehicle flies the approach height above the target
    start_z = traj.start_m[2] if traj is not None and isinstance(spec, MissionSpec) else (0.0 if on_pad else 1.0)
    lift = opts.alt_offset_m + (opts.landing.approach_m if on_pad else 0.0)
    takeoff = opts.takeoff_alt_m or max(0.3, start_z + lift)
    pose = pose_source(opts, spec)  # (a bad one is an error before anything is opened or said)
    if opts.view != "none" and not available():
        raise ConfigError(f"--view {opts.view} needs Rerun's viewer: {INSTALL}")
    cfg = flight_config(opts, takeoff, traj.obstacles if traj is not None else (),
                        traj.avoidance if traj is not None else None)
    # the bundled simulator waits for us, and the machine runs on its clock; not about a feed (lps:, mocap:,
    # mavlink:, or --vehicle-pose), whose sender keeps the wall's
    lockstep = (opts.connect is None or opts.lockstep) and isinstance(spec, MissionSpec) and pose is None
    if opts.lockstep and not lockstep:
        raise ConfigError("--lockstep is for a flight about a mission's target: a feed's sender keeps the wall clock")
    if lockstep:
        cfg = replace(cfg, speedup=1.0)
    elif math.isinf(opts.speedup):
        raise ConfigError("--speedup max is for the bundled simulator in lockstep (about a mission's target): "
                          "give a number")
    url = opts.connect or "udpin:127.0.0.1:0"
    wanted = {cfg.vehicle_sysid} | ({spec.sysid} if isinstance(spec, MavlinkSpec) else set())
    key = link_key(opts)
    stations = Stations.open(opts.forward_to) if opts.forward_to else None
    base = {"mission": name, "log_dir": str(log_dir), "version": __version__, "started": started,
            "config": options.for_summary(opts)}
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
    target = target_source(spec, traj, link, opts, cfg, source)
    session = Session(link, cfg, target, traj.duration_s if traj is not None else None,
                      csv_path=log_dir / f"{name}.csv", quiet=opts.quiet, pose=pose,
                      pose_origin=opts.pose.pose_origin, lockstep=lockstep)
    session.figure_format = opts.figure_format
    recording = (open_recording(opts.view, opts.view_bind, log_dir, name, lockstep)
                 if not (opts.no_record and opts.view == "none") else None)
    if recording is not None:
        session.record(recording.channel(),
                       mission_path(traj, opts.alt_offset_m) if isinstance(spec, MissionSpec) else [])
    session.progress = lambda: write_json(summary_path, {**base, **progress_summary(session, name), "exit_code": None})
    sim = None
    code = 0
    try:
        if opts.connect is None:
            port = link.local_port
            if port is None:
                raise ConfigError(f"cannot tell which port {url} bound for the bundled simulator")
            sim = start_bundled_sim(port, cfg.vehicle_sysid, traj, opts.speedup, list(opts.sim_param), log_dir, key,
                                    lockstep=lockstep)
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
    recorded = recording.close() if recording is not None else None
    if opts.metrics_from_s is not None:
        metrics_from = opts.metrics_from_s
    else:
        metrics_from = traj.start_delay_s if traj is not None and isinstance(spec, MissionSpec) else 0.0
    summary = write_logs(session, log_dir, name, metrics_from)
    summary["recording"] = recorded or {"rrd": None, "why": f"no Rerun: {INSTALL}"}
    if code == 0 and (entered := margin_entered(summary.get("obstacles"))) is not None:
        print(f"apf-gcs: error: {entered}", file=sys.stderr)  # the job was not done safely: no success
        code, summary["error"] = entered.exit_code, str(entered)
    summary.update(exit_code=code, **base)
    write_json(summary_path, summary)
    return code, summary


def open_recording(view: str, bind: str, log_dir: Path, name: str, lockstep: bool = False):
    """The flight's Rerun recording (``tools/recording.py``): flight.rrd in the log folder, and the live viewer of
    ``--view``; None without the ``view`` extra (and then ``--view`` is a one-line error). ``lockstep``: the
    flight's simulator waits for it, so the recording may wait for its worker too, and keeps every frame."""
    if not available():
        if view != "none":
            raise ConfigError(f"--view {view} needs Rerun's viewer: {INSTALL}")
        return None
    log_dir.mkdir(parents=True, exist_ok=True)
    recording = Recording(log_dir / "flight.rrd", view, bind, name=f"{name}-{log_dir.name}", block=lockstep,
                          mcap_path=log_dir / "flight.mcap")
    if recording.url is not None:
        print(f"apf-gcs: the live view: {recording.url}", file=sys.stderr)
    return recording


def mission_path(traj, alt_offset_m: float, step_s: float = 0.25) -> list:
    """The mission's path in the flight's frame (ENU m, the altitude offset added), for the view."""
    if traj is None:
        return []
    return [(p[0], p[1], p[2] + alt_offset_m) for p in (traj.at(k * step_s)[0]
                                                          for k in range(int(traj.duration_s / step_s) + 1))]


def link_key(opts: FlyOptions) -> bytes | None:
    """The link's signing key: --signing-key's, or for the bundled sim a fresh one of this run only
    (no other local process gets in), or none."""
    if opts.signing_key:
        return signing_key(opts.signing_key)
    return secrets.token_bytes(32) if not opts.connect else None


async def check_command(opts: FlyOptions) -> int:
    """``apf-gcs --check``: the readiness table; 0 if ready, 4 if not, 3 with no vehicle."""
    from apf_gcs.flight.check import CHECK_LISTEN_S, Readiness, check, table
    from apf_gcs.mavlink.link import Link

    url = opts.connect or "udpin:127.0.0.1:0"
    key = link_key(opts)
    log_dir = (opts.log_dir or Path("runs") / f"check-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    sim = None
    try:
        link = await Link.open(url, tlog_path=log_dir / "check.tlog", wanted_sysids={opts.vehicle_sysid},
                               signing_key=key)
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    try:
        if opts.connect is None:
            sim = start_bundled_sim(link.local_port or 0, opts.vehicle_sysid, None, opts.speedup,
                                    list(opts.sim_param), log_dir, key)
        held_to = Readiness(opts.vehicle_sysid, opts.vehicle_compid, opts.envelope.battery(), opts.fence.fence(),
                            pose=pose_source(opts, flight_target(opts)), speedup=opts.speedup,
                            pose_agree_m=opts.pose.pose_agree_m)
        readiness = await check(link, opts.vehicle_sysid, opts.vehicle_compid, opts.rate_hz, CHECK_LISTEN_S,
                                opts.heartbeat_timeout_s, held_to, opts.pose.pose_origin)
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        link.close()
        if sim is not None:
            stop_process(sim)
    rows = readiness.rows(time.monotonic(), opts.rate_hz)
    ready = readiness.ready(time.monotonic(), opts.rate_hz)
    if opts.json:
        print(json.dumps(json_safe({"connect": url, "ready": ready, "rows": [r.__dict__ for r in rows]}),
                         allow_nan=False))
    else:
        print(f"apf-gcs --check {opts.connect or '(the bundled apf-sim)'}:\n{table(rows)}\n"
              + ("ready to fly" if ready else "NOT READY: apf-gcs would wait for the items above, or stop"))
    return 0 if ready else 4
