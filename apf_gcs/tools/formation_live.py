"""``apf-gcs formation MISSION [--connect URL ...] [flight options]``: N vehicles about one target.

The mission's ``formation:`` block gives the slots (one vehicle each). Every vehicle is its own flight
(``flight.machine.Flight``: its phases, failsafes and envelope) on its own link, all in one event loop;
``flight.formation.FormationHub`` gives each its slot and the others as moving obstacles. Without
--connect, one bundled apf-sim per slot, each booted under its slot with its own home (its own local
frame, as separate vehicles have). With --connect, one per vehicle, in slot order; ``--sysids`` names
their system ids (default every one --sysid's).

Logs: LOG_DIR/vehicle-K/ (each flight's .tlog, CSV, figure, summary.json) and LOG_DIR/summary.json,
the formation's: each vehicle's slot RMS, the nearest two vehicles, the time they were nearer than the
minimum separation, who was lost and why. Exit codes: 0 when every vehicle flew the whole mission and
none came nearer than the minimum; 13 when a vehicle was lost (the others held their slots, then ended
with their end action); 12 when a margin was entered; otherwise a vehicle's own code.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apf_gcs import __version__
from apf_gcs.core import frames, options
from apf_gcs.core.errors import ApfError, ConfigError, FormationBroken, ObstacleMarginEntered, TargetLost
from apf_gcs.core.kinds import EndAction
from apf_gcs.flight.specs import MavlinkSpec, MissionSpec
from apf_gcs.flight.stream import FALLBACK_LIMITS

from .config import FlyOptions, elsewhere
from .summary import json_safe, margin_entered, write_json

# without --connect: what the bundled formation flies (as offline: tools/formation_sim.py), unless given
BUNDLED_DEFAULTS = (("--law", "preview"), ("--output", "attitude"), ("--airframe", "multirotor"))
BUNDLED_MODEL = "rigid-body"
FORMATION_FLAGS = (  # the formation's own arguments (split_vehicles), and what each means
    ("MISSION", "the mission file (or a packaged mission's name) with a formation: its slots, one vehicle each"),
    ("--connect URL", "once per slot, in slot order (none: a bundled apf-sim per slot)"),
    ("--sysids A,B,...", "their system ids (default --sysid for all; bundled 1..N)"),
    ("--formation-hold S", "after a vehicle is lost, the others hold their slots this long (vehicle s, default "
                           "10), then end (exit 13)"),
)
FORMATION_USE = ("apf-gcs formation MISSION [--connect URL ...] [--sysids A,B,...] [--formation-hold S] "
                 "[flight options]: the mission's formation slots, one vehicle each (docs/formations.md)")
FORMATION_HELP = (f"{FORMATION_USE}. " + "; ".join(f"{flag.split()[0]}: {text}" for flag, text in FORMATION_FLAGS)
                  + ". Every flight option below applies to every vehicle; --duration is the formation's.")
CONDUCT_S = 0.02  # wall seconds between the conductor's looks at the vehicles
SUMMARY_WALL_S = 2.0  # the formation's summary so far is rewritten this often (a kill -9 leaves it)

if TYPE_CHECKING:
    from apf_gcs.flight.session import Session
    from apf_gcs.mavlink.link import Link


def split_vehicles(argv: list[str]) -> tuple[str | None, list[str], list[int] | None, float, list[str]]:
    """The formation's own arguments out of argv: MISSION, every --connect, --sysids, --formation-hold;
    the rest is every vehicle's flight options."""
    mission, urls, sysids, hold, rest = None, [], None, 10.0, []
    it = iter(argv)
    for a in it:
        key, _, inline = a.partition("=")
        if key in ("--connect", "--sysids", "--formation-hold"):
            value = inline if inline else next(it, None)
            if value is None:
                raise ConfigError(f"{key} needs a value")
            if key == "--connect":
                urls.append(value)
            elif key == "--sysids":
                try:
                    sysids = [int(x) for x in value.split(",")]
                except ValueError:
                    raise ConfigError(f"--sysids: a comma-separated list of system ids, got {value!r}") from None
                if any(not 1 <= s <= 255 for s in sysids):
                    raise ConfigError(f"--sysids: system ids are 1..255, got {value!r}")
            else:
                try:
                    hold = float(value)
                except ValueError:
                    hold = math.nan
                if not (math.isfinite(hold) and hold >= 0):
                    raise ConfigError(f"--formation-hold: seconds >= 0, got {value!r}")
        elif mission is None and not a.startswith("-"):
            mission = a
        else:
            rest.append(a)
    return mission, urls, sysids, hold, rest


def bundled_homes(hub, n: int) -> list[tuple[float, float, float]]:
    """Each bundled apf-sim's home: the mission frame's origin (BUNDLED_HOME) moved to where its slot is at
    the mission's start, so each boots under its slot, in its own local frame."""
    from .bundled import BUNDLED_HOME

    hub.reference = BUNDLED_HOME
    target, _ = hub.traj.at(0.0)
    heading = hub.course(0.0)
    from apf_gcs.core.formation import slot_point

    homes = []
    for k in range(n):
        e, nn, _ = slot_point(target, heading, hub.slots_m[k], hub.params.frame)
        homes.append(frames.ned_to_geodetic((nn, e, 0.0), *BUNDLED_HOME))
    return homes


async def formation_command(argv: list[str]) -> int:
    """The command line's formation: parse, fly every vehicle, summarise; returns the exit code."""
    from apf_gcs.core.mission import load_mission
    from apf_gcs.flight.barrier import StepBarrier
    from apf_gcs.flight.formation import FormationHub

    from .live import feed_source, flight_target, open_recording

    parser = options.parser(FlyOptions, "apf-gcs formation", FORMATION_HELP, __version__)
    if any(a in ("-h", "--help") for a in argv):
        parser.parse_args(["--help"])  # (prints the formation's own flags, then every vehicle's; exits 0)
    mission, urls, sysids, hold_s, rest = split_vehicles(argv)
    if mission is None:
        raise ConfigError("apf-gcs formation MISSION: a mission file (or a packaged mission's name) with a "
                          "formation: block")
    if not urls:  # the bundled simulators fly the rigid-body multirotor, as a real vehicle's configuration
        given = {a.partition("=")[0] for a in rest}
        rest = [*rest, *(x for k, v in BUNDLED_DEFAULTS if k not in given for x in (k, v))]
    notes: list[str] = []
    opts = options.resolve(FlyOptions, parser.parse_args([*rest, "--mission", mission]), "apf-gcs formation",
                           notes, elsewhere(FlyOptions))
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    assert opts.mission is not None
    traj = load_mission(opts.mission)
    if traj.formation is None:
        raise ConfigError(f"{mission}: no formation: block (its slots_m, one per vehicle)")
    slots, params = traj.formation
    n = len(slots)
    if urls and len(urls) != n:
        raise ConfigError(f"{mission} has {n} slots and {len(urls)} --connect: give one per slot")
    if sysids is not None and len(sysids) != n:
        raise ConfigError(f"--sysids names {len(sysids)} system ids for {n} vehicles")
    if opts.end_action == EndAction.LAND_ON_TARGET:
        raise ConfigError("--end land-on-target: a formation has no pad to land on (--end hold or land)")
    spec = flight_target(opts)
    if opts.pose.pose_source is not None:
        raise ConfigError("--vehicle-pose: a formation flies vehicles with their own position (not supported yet)")
    ids = sysids or ([opts.vehicle_sysid] * n if urls else list(range(1, n + 1)))
    # a feed's measured course turns the slots no faster than the outer slot can follow within --max-speed (or,
    # not given, the cautious limit a flight takes from an autopilot that does not say its own)
    params = replace(params, max_slot_speed_m_s=opts.limits.max_speed_m_s or FALLBACK_LIMITS.horizontal_m_s)
    # the bundled simulators about a mission step together, in lockstep, and the hub runs on their clock; about a
    # feed (whose sender keeps the wall's), or on --connect, each vehicle keeps its own pace
    barrier = StepBarrier() if not urls and isinstance(spec, MissionSpec) else None
    if barrier is None and math.isinf(opts.speedup):
        raise ConfigError("--speedup max is for the bundled simulators in lockstep (about a mission's target): "
                          "give a number")
    hub = FormationHub(traj, [tuple(s) for s in slots], params, 1.0 if barrier else opts.speedup,
                       opts.alt_offset_m, hold_s=hold_s, duration_s=opts.duration_s)
    started = time.strftime("%Y%m%d-%H%M%S")
    log_dir = (opts.log_dir or Path("runs") / f"{traj.name}-formation-{started}").resolve()
    heard = frozenset({spec.sysid} if isinstance(spec, MavlinkSpec) else ())  # a MAVLink target: on vehicle 1's link
    recording = (open_recording(opts.view, opts.view_bind, log_dir, f"{traj.name}-formation", barrier is not None)
                 if not (opts.no_record and opts.view == "none") else None)
    flights = [Vehicle(k, replace(opts, connect=urls[k] if urls else None, vehicle_sysid=ids[k]), hub, log_dir, traj,
                       heard if k == 0 else frozenset(), barrier, recording) for k in range(n)]
    base = {"mission": traj.name, "log_dir": str(log_dir), "version": __version__, "started": started,
            "vehicles": n, "config": options.for_summary(opts)}
    write_json(log_dir / "summary.json", {**base, "end_reason": "connecting", "exit_code": None})
    homes = bundled_homes(hub, n) if not urls else [None] * n
    try:
        for v, home in zip(flights, homes, strict=True):
            await v.open(home)
        if not isinstance(spec, MissionSpec):
            hub.feed = feed_source(spec, flights[0].link, opts)
        codes = await conduct(hub, flights, lambda: write_json(
            log_dir / "summary.json", {**base, "end_reason": "in flight", "exit_code": None, **hub.summary()}),
            clock=(lambda: barrier.clock_s) if barrier is not None else time.monotonic)
    finally:
        for v in flights:
            v.close()
    recorded = recording.close() if recording is not None else None
    summary = formation_summary(hub, flights, codes, base)
    summary["recording"] = recorded or {"rrd": None, "why": "no Rerun: pip install 'apf-gcs[view]'"}
    write_json(log_dir / "summary.json", summary)
    if opts.json:
        print(json.dumps(json_safe(summary), allow_nan=False))
    else:
        rms = ", ".join("-" if r is None else f"{r:.3f}" for r in summary["slot_rms_m"])
        slipped = summary["schedule_slipped"]
        caveat = f" (not a measurement: vehicle {', '.join(map(str, slipped))}'s schedule slipped)" if slipped else ""
        print(f"{traj.name}: formation of {n}: {summary['end_reason']}; slot RMS {rms} m{caveat}; nearest two "
              f"{summary['min_separation_m']:.2f} m (min {params.min_separation_m:g} m, "
              f"{summary['inside_separation_s']:.1f} s nearer)\n  logs in {log_dir}")
    if summary.get("error"):
        print(f"apf-gcs: error: {summary['error']}", file=sys.stderr)
    return summary["exit_code"]


class Vehicle:
    """One vehicle of the formation: its options, link, session and (bundled) simulator."""

    def __init__(self, index: int, opts: FlyOptions, hub, log_dir: Path, traj,
                 heard: frozenset[int] = frozenset(), barrier=None, recording=None) -> None:
        from apf_gcs.core.obstacles import avoid_params_for

        from .live import flight_config

        self.index, self.opts, self.hub, self.traj = index, opts, hub, traj
        self.heard = set(heard)  # other systems its link is to hear (a MAVLink target)
        self.log_dir = log_dir / f"vehicle-{index + 1}"
        slot_z = hub.slots_m[index][2] if len(hub.slots_m[index]) > 2 else 0.0
        takeoff = opts.takeoff_alt_m or max(0.3, traj.start_m[2] + opts.alt_offset_m + slot_z)
        # the hub ends the track (the mission's time is the formation's), so no duration of its own
        cfg = replace(flight_config(opts, takeoff, traj.obstacles, traj.avoidance), duration_s=math.inf)
        self.lockstep = barrier is not None  # its bundled simulator waits for it, stepping with the others
        self.barrier = barrier
        self.recording = recording  # the formation's (tools/recording.py): this vehicle's channel in it
        if self.lockstep:
            cfg = replace(cfg, speedup=1.0)  # (its machine runs on the vehicle's clock)
        if opts.connect is None:  # the bundled rigid body stops as a multirotor does, not as the AR Drone
            cfg = replace(cfg, avoid=avoid_params_for("multirotor", traj.avoidance))
        self.cfg = cfg
        self.link: Link | None = None
        self.session: Session | None = None
        self.sim: Any = None  # the bundled apf-sim's process
        self.code = 0

    async def open(self, home) -> None:
        from apf_gcs.flight.formation import SlotTarget
        from apf_gcs.flight.session import Session
        from apf_gcs.mavlink.link import Link

        from .bundled import sim_exit_reason, start_bundled_sim
        from .live import link_key
        from .summary import progress_summary

        key = link_key(self.opts)
        url = self.opts.connect or "udpin:127.0.0.1:0"
        self.link = link = await Link.open(url, tlog_path=self.log_dir / "flight.tlog",
                                           wanted_sysids={self.cfg.vehicle_sysid} | self.heard, signing_key=key)
        target = SlotTarget(self.hub, self.index)
        self.session = s = Session(link, self.cfg, target, None, csv_path=self.log_dir / f"{self.traj.name}.csv",
                                   quiet=True, status_line=False, signals=False, lockstep=self.lockstep)
        if self.barrier is not None:
            s.barrier = self.barrier
            self.barrier.join(s)
        if self.recording is not None:  # in the world frame: this vehicle's origin in it, once the hub knows it
            member = self.hub.members[self.index]
            s.record(self.recording.channel(f"vehicle-{self.index + 1}", lambda: member.origin_enu_m))
        self.hub.members[self.index].flight = s.flight
        summary_path, name = self.log_dir / "summary.json", self.traj.name
        s.progress = lambda: write_json(summary_path, {**progress_summary(s, name), "exit_code": None})
        if self.opts.connect is None:
            self.sim = start_bundled_sim(link.local_port or 0, self.cfg.vehicle_sysid, None, self.opts.speedup,
                                         list(self.opts.sim_param), self.log_dir, key, home=home,
                                         model=BUNDLED_MODEL, lockstep=self.lockstep)
            sim, logf = self.sim, self.log_dir / "apf-sim.log"
            s.peer_gone = lambda: sim_exit_reason(sim, logf)

    async def run(self) -> int:
        assert self.session is not None
        code: int
        try:
            code = (await self.session.run()).exit_code
        except ApfError as exc:
            print(f"apf-gcs: vehicle {self.index + 1}: error: {exc}", file=sys.stderr)
            code = exc.exit_code
        self.code = code
        return code

    def close(self) -> None:
        from .bundled import stop_process

        if self.link is not None:
            self.link.close()
        if self.sim is not None:
            stop_process(self.sim)

    @property
    def ended(self) -> str | None:
        """Why its flight ended (or is ending), or None while it flies."""
        f = self.session.flight if self.session is not None else None
        if f is None:
            return None
        reason, error = f.ending if f.ending is not None else (
            (f.outcome.reason, f.outcome.error) if f.outcome is not None else (None, None))
        if reason is None or error is None or str(error) in reason:
            return reason
        return f"{reason} ({error})"

    @property
    def tracking(self) -> bool:
        return self.session is not None and self.session.flight.track_t0_ms is not None


async def conduct(hub, vehicles: list[Vehicle], progress=lambda: None, clock=time.monotonic) -> list[int]:
    """Fly every vehicle; start the formation's clock, end it at the mission's end, hold it on a loss.
    ``progress()`` writes the formation's summary so far (every SUMMARY_WALL_S); ``clock()``: the formation's
    time (the wall's; in lockstep the barrier's, the slowest vehicle's)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    done: set[int] = set()

    def watch(now: float) -> None:
        ended = [None if k in hub.ended_by_formation else v.ended for k, v in enumerate(vehicles)]
        hub.watch(now, [v.tracking for v in vehicles], ended)

    async def conductor() -> None:
        next_progress = time.monotonic()
        while len(done) < len(vehicles):
            now = clock()
            if time.monotonic() >= next_progress:
                next_progress = time.monotonic() + SUMMARY_WALL_S
                progress()
            watch(now)
            why: tuple[str, ApfError | None] | None = None
            if stop.is_set():
                why = ("interrupted", None)
            elif hub.complete(now):
                why = ("formation complete", None)
            elif hub.held_long_enough(now):
                lost = "; ".join(f"{m.name}: {m.lost}" for m in hub.lost)
                text = f"formation broken: {lost}; the others held their slots for {hub.hold_s:g} s"
                why = (text, FormationBroken(text, vehicles[0].cfg.end_action))
            if why is not None:
                for k, v in enumerate(vehicles):
                    assert v.session is not None
                    f = v.session.flight
                    if f.ending is None and f.outcome is None:
                        hub.ended_by_formation.add(k)
                        if why[0] == "interrupted":
                            f.request_stop()
                        else:
                            f.finish(why[0], why[1], now)
                        v.session.execute()
            await asyncio.sleep(CONDUCT_S)
        watch(clock())  # the last to end may all have ended within one period: seen ending too

    async def one(k: int, v: Vehicle) -> int:
        try:
            return await v.run()
        finally:
            done.add(k)

    feed = asyncio.ensure_future(hub.feed.run()) if hub.feed is not None else None  # a feed's target: receive
    try:
        await asyncio.gather(conductor(), *(one(k, v) for k, v in enumerate(vehicles)))
    finally:
        if feed is not None:
            feed.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await feed
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    return [v.code for v in vehicles]


def formation_end(lost: list[tuple[str, str]], feed: bool, inside_s: float, min_separation_m: float,
                  per: list[dict]) -> tuple[str, int, str | None]:
    """The formation's end reason, exit code and error. A vehicle lost breaks the formation (exit 13); two
    vehicles nearer than the minimum (exit 12) come next, whatever else ended the flight, even a feed's target
    lost by every vehicle (exit 6, as a single flight ends); else the worst vehicle's own end. ``lost``: each
    lost vehicle's name and why."""
    said = [f"{name}: {why}" for name, why in lost]
    target_lost = bool(lost) and feed and all(why.startswith("target lost") for _, why in lost)
    if lost and not target_lost:
        reason = "formation broken: " + "; ".join(said)
        return reason, FormationBroken.exit_code, reason
    if inside_s > 0:
        err = ObstacleMarginEntered(f"two vehicles were nearer than {min_separation_m:g} m for {inside_s:.2f} s"
                                    + ("; then the target was lost" if target_lost else ""))
        return "separation entered", err.exit_code, str(err)
    if target_lost:
        return "target lost", TargetLost.exit_code, "; ".join(said)
    worst = next((s for s in per if s["exit_code"] != 0), None)
    if worst is None:
        return per[0]["end_reason"], 0, None
    return f"vehicle {worst['vehicle']}: {worst['end_reason']}", worst["exit_code"], worst.get("error")


def formation_summary(hub, vehicles: list[Vehicle], codes: list[int], base: dict) -> dict:
    """Each vehicle's logs and summary, and the formation's own."""
    from .summary import write_logs

    per = []
    for v, code in zip(vehicles, codes, strict=True):
        assert v.session is not None
        s = write_logs(v.session, v.log_dir, v.traj.name, 0.0)
        entered = margin_entered(s.get("obstacles"))
        if code == 0 and entered is not None:
            code, s["error"] = entered.exit_code, str(entered)
        s.update(exit_code=code, vehicle=v.index + 1, sysid=v.cfg.vehicle_sysid, connect=v.opts.connect)
        write_json(v.log_dir / "summary.json", s)
        per.append(s)
    fs = hub.summary()
    reason, code, error = formation_end([(str(m.name), str(m.lost)) for m in hub.lost], hub.feed is not None,
                                        fs["inside_separation_s"], hub.params.min_separation_m, per)
    slipped = [s["vehicle"] for s in per if (s.get("schedule") or {}).get("slipped")]
    return {**base, "end_reason": reason, "exit_code": code, "error": error, **fs, "schedule_slipped": slipped,
            "per_vehicle": [{k: s.get(k) for k in ("vehicle", "sysid", "connect", "exit_code", "end_reason",
                                                   "autopilot", "final_mode", "final_armed", "log_dir")}
                            | {"summary": str(v.log_dir / "summary.json")} for s, v in zip(per, vehicles, strict=True)]}
